"""The guest kernel's threads: found by their flag, their CPU time read, the busy ones picked."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from traction_control.analysis.kernel_threads import (PF_KTHREAD, busiest_kernel_threads,
                                                      ThreadCpuCounter, cpu_by_name,
                                                      kernel_threads, ran_since, snapshot,
                                                      thread_cpu_s)


def _fake_proc(root: Path, threads: dict[int, tuple[str, int, int]]) -> Path:
    """A /proc with ``pid -> (name, flags, CPU time [ns])``, in the kernel's formats."""
    for pid, (name, flags, ns) in threads.items():
        (root / str(pid)).mkdir()
        rest = ["S", "2", "0", "0", "0", "-1", str(flags)] + ["0"] * 40
        (root / str(pid) / "stat").write_text(f"{pid} ({name}) {' '.join(rest)}\n")
        (root / str(pid) / "schedstat").write_text(f"{ns} 1000 7\n")
    (root / "self").mkdir()
    (root / "stat").write_text("cpu 1 2 3\n")
    return root


def test_kernel_threads_are_told_from_processes_by_their_flag(tmp_path: Path) -> None:
    proc = _fake_proc(tmp_path, {350: ("kdamond.0", PF_KTHREAD | 0x40, 5),
                                 12: ("kworker/0:1-events (x) y", PF_KTHREAD, 7),
                                 4000: ("python3", 0x400100, 9)})
    assert kernel_threads(proc) == {350: "kdamond.0", 12: "kworker/0:1-events (x) y"}
    assert thread_cpu_s(350, proc) == pytest.approx(5e-9)
    assert thread_cpu_s(9999, proc) is None  # ended


def test_on_this_machine_kernel_threads_are_found_and_this_process_is_not_one() -> None:
    found = kernel_threads()
    assert 2 in found and found[2] == "kthreadd"
    assert os.getpid() not in found


def test_the_counter_sums_the_threads_and_keeps_the_last_value_of_one_that_ended(
        tmp_path: Path) -> None:
    proc = _fake_proc(tmp_path, {350: ("kdamond.0", PF_KTHREAD, 2_000_000),
                                 12: ("kworker/0:1", PF_KTHREAD, 1_000_000)})
    with ThreadCpuCounter([350, 12, 9999], proc) as read:  # 9999: no such thread
        assert read() == pytest.approx(0.003)
        (proc / "350" / "schedstat").write_text("5000000 0 1\n")
        assert read() == pytest.approx(0.006)
        (proc / "12" / "schedstat").write_text("")  # what a thread that ended reads
        assert read() == pytest.approx(0.006)  # the kworker ended: its 1 ms stays counted
        (proc / "350" / "schedstat").write_text("6000000 0 1\n")
        assert read() == pytest.approx(0.007)
    assert read() == pytest.approx(0.007)  # closed: the last values
    with ThreadCpuCounter([], proc) as nothing:
        assert nothing() is None


def test_on_this_machine_a_thread_that_ends_keeps_its_count() -> None:
    """A real thread's schedstat held open: it grows while the thread spins, and once the
    thread has ended the counter stays at its last value."""
    started, stop = threading.Event(), threading.Event()
    tids: list[int] = []

    def spin() -> None:
        tids.append(threading.get_native_id())
        started.set()
        while not stop.is_set():
            pass
    thread = threading.Thread(target=spin)
    thread.start()
    started.wait()
    with ThreadCpuCounter(tids, Path(f"/proc/{os.getpid()}/task")) as read:
        first = read()
        time.sleep(0.05)
        busy = read()
        stop.set()
        thread.join()
        # join returns once Python is done with the thread; the kernel's task may still be
        # on its way out (and count CPU time) until its /proc entry goes
        task = Path(f"/proc/{os.getpid()}/task/{tids[0]}")
        deadline = time.monotonic() + 5.0
        while task.exists() and time.monotonic() < deadline:
            time.sleep(0.001)
        assert not task.exists()
        gone = read()
        assert read() == gone  # ended: it grows no more
    assert first is not None and busy is not None and gone is not None
    assert gone >= busy > first  # it spun meanwhile


def test_the_busiest_are_the_ones_that_ran_during_the_probe(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    proc = _fake_proc(tmp_path, {350: ("kdamond.0", PF_KTHREAD, 10),
                                 12: ("kworker/0:1", PF_KTHREAD, 10),
                                 13: ("idle_inject", PF_KTHREAD, 10**12),
                                 4000: ("python3", 0, 10)})

    def sleep(_: float) -> None:  # during a probe: kdamond runs 3 ms, the kworker 1 ms
        for pid, ran_ns in ((350, 3_000_000), (12, 1_000_000), (4000, 9_000_000)):
            now = int((proc / str(pid) / "schedstat").read_text().split()[0])
            (proc / str(pid) / "schedstat").write_text(f"{now + ran_ns} 0 1\n")
    monkeypatch.setattr(time, "sleep", sleep)
    assert list(busiest_kernel_threads(1.0, count=4, proc=proc).items()) == [
        (350, "kdamond.0"), (12, "kworker/0:1")]  # idle_inject ran long ago, not since;
    assert list(busiest_kernel_threads(1.0, count=1, proc=proc)) == [350]  # python3 is no
    # kernel thread


def test_on_this_machine_the_busiest_are_kernel_threads_that_ran() -> None:
    threads = busiest_kernel_threads(0.3)
    assert len(threads) <= 4
    every = kernel_threads()
    for pid in threads:  # (a kworker's name changes with the work it does)
        assert pid in every and (thread_cpu_s(pid) or 0.0) > 0.0


def test_what_each_ran_over_a_stretch_is_summed_by_name_longest_first(tmp_path: Path) -> None:
    proc = _fake_proc(tmp_path, {350: ("kdamond.0", PF_KTHREAD, 10_000_000),
                                 12: ("kworker/0:1", PF_KTHREAD, 0),
                                 13: ("kworker/0:1", PF_KTHREAD, 0),
                                 14: ("rcu_preempt", PF_KTHREAD, 0),
                                 15: ("ksoftirqd/0", PF_KTHREAD, 0)})
    before = snapshot(proc)
    assert before[350] == ("kdamond.0", pytest.approx(0.01))
    for pid, ns in ((350, 50_000_000), (12, 2_000_000), (13, 3_000_000), (14, 1_000_000),
                    (15, 4_000_000)):
        (proc / str(pid) / "schedstat").write_text(f"{ns} 0 1\n")
    ran = ran_since(before, proc)
    assert ran == {350: pytest.approx(0.04), 12: pytest.approx(0.002),
                   13: pytest.approx(0.003), 14: pytest.approx(0.001),
                   15: pytest.approx(0.004)}
    top = cpu_by_name(before, ran)
    assert list(top) == ["kdamond.0", "kworker/0:1", "ksoftirqd/0"]  # 40, 5 (2 + 3), 4 ms
    assert top["kworker/0:1"] == pytest.approx(5.0)
