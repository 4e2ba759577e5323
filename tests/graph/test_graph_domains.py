"""DDS domain leases: concurrent runs on one machine never share a domain."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from traction_control.graph.domains import DOMAIN_IDS, DomainLease, lock_directory
from traction_control.graph.processes import GraphError

HOLDER = """
import sys, time
from traction_control.graph.domains import DomainLease
lease = DomainLease(int(sys.argv[1]) if len(sys.argv) > 1 else None)
print(lease.domain_id, flush=True)
time.sleep(600)
"""


def _holder(*args: str) -> tuple[subprocess.Popen, int]:
    """A process that leases a domain and sleeps; returns it and its domain."""
    process = subprocess.Popen([sys.executable, "-c", HOLDER, *args], stdout=subprocess.PIPE,
                               text=True)
    assert process.stdout is not None
    return process, int(process.stdout.readline())


def test_a_domain_held_by_another_process_is_refused_and_free_again_once_it_is_killed() -> None:
    process, held = _holder()
    try:
        with pytest.raises(GraphError, match=f"DDS domain {held} is held by another run"):
            DomainLease(held)
        for _ in range(20):  # a domain at random is never the held one
            with DomainLease() as lease:
                assert lease.domain_id != held and lease.domain_id in DOMAIN_IDS
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    with DomainLease(held) as lease:  # the kernel dropped the killed holder's lock
        assert lease.held and lease.domain_id == held
    assert not lease.held
    assert (lock_directory() / f"{held}.lock").is_file()


def test_a_child_process_does_not_inherit_the_lease() -> None:
    lease = DomainLease()
    # close_fds=False: the child gets every inheritable descriptor; the lock's is not one
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"],
                             close_fds=False)
    try:
        time.sleep(0.2)
        lease.release()
        with DomainLease(lease.domain_id) as again:  # the sleeping child holds nothing
            assert again.domain_id == lease.domain_id
    finally:
        child.kill()
        child.wait(timeout=10)


def test_when_every_domain_is_held_the_lease_says_so_and_a_wrong_id_is_named() -> None:
    held = []
    try:
        with pytest.raises(GraphError, match="every DDS domain 1..101 is held"):
            for _ in range(len(DOMAIN_IDS) + 1):
                held.append(DomainLease())
        assert len({lease.domain_id for lease in held}) == len(held) > 0
    finally:
        for lease in held:
            lease.release()
    for wrong in (0, 102):
        with pytest.raises(GraphError, match=f"domain_id {wrong}: expected 1..101"):
            DomainLease(wrong)
