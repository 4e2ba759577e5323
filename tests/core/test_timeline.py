"""The typical step from node timelines (``analysis.timeline``), on files written by hand:
medians, occurrences, the step an event belongs to, per-node sums, refused files, the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from traction_control.analysis.timeline import (critical_path, format_late, late_samples,
                                                node_shares, read_node_file, read_timeline,
                                                step_length_us, step_profile, still_us,
                                                write_report)
from traction_control.cli import main
from traction_control.errors import TimelineError

STEP_NS = 1_000_000  # 1 ms steps
T0 = 5_000_000_000


def _write(folder: Path, node: str, rows: list[tuple]) -> None:
    """Rows (kind, topic, start, end, cpu[, stamp]) as a node writes them."""
    folder.mkdir(parents=True, exist_ok=True)
    text = "kind,topic,start_ns,end_ns,cpu_ns,stamp_ns\n" + "".join(
        ",".join(str(v) for v in (*row, 0)[:6]) + "\n" for row in rows)
    (folder / f"{node}.csv").write_text(text, encoding="utf-8")


def _synthetic(folder: Path, steps: int = 30) -> None:
    """The plant publishes /clock at each step's start and takes the command 900 us later
    (its callback, 300 us, runs into the next step); the estimator's callback starts 100 us
    + k us into step k (so its median is known), twice per step on /imu, and on /rare only
    in every third step."""
    plant, estimator = [], []
    for k in range(steps):
        t = T0 + k * STEP_NS
        plant.append(("publish", "/clock", t, t + 10_000, 8_000))
        plant.append(("callback", "/cmd", t + 900_000, t + 1_200_000, 100_000 + k * 1000))
        estimator.append(("callback", "/wheels", t + 100_000 + k * 1000, t + 150_000 + k * 1000,
                          40_000))
        estimator.append(("callback", "/imu", t + 200_000, t + 210_000, 9_000))
        estimator.append(("callback", "/imu", t + 300_000, t + 330_000, 20_000))
        if k % 3 == 0:
            estimator.append(("callback", "/rare", t + 400_000, t + 401_000, 1_000))
    _write(folder, "plant_simulator", plant)
    _write(folder, "state_estimator", estimator)


def test_the_typical_step_is_the_median_of_each_event_after_its_step_start(tmp_path: Path
                                                                            ) -> None:
    _synthetic(tmp_path / "timeline")
    events = read_timeline(tmp_path)  # a run folder: its timeline/ is read
    assert len(events) == 30 * 5 + 10
    assert [e.start_ns for e in events] == sorted(e.start_ns for e in events)
    profile = step_profile(events, skip_steps=5)
    # steps 5..28 (the 30th is open-ended): 24; /rare in 8 of them, under half: left out
    by_name = {(s.node, s.topic, s.occurrence): s for s in profile}
    assert set(by_name) == {("plant_simulator", "/clock", 0), ("plant_simulator", "/cmd", 0),
                            ("state_estimator", "/wheels", 0), ("state_estimator", "/imu", 0),
                            ("state_estimator", "/imu", 1)}
    assert all(s.steps == 24 for s in profile)
    wheels = by_name[("state_estimator", "/wheels", 0)]
    assert wheels.start_us == pytest.approx(100.0 + 16.5)  # k = 5..28: median k 16.5
    assert wheels.wall_us == pytest.approx(50.0) and wheels.cpu_us == pytest.approx(40.0)
    first, second = by_name[("state_estimator", "/imu", 0)], by_name[("state_estimator",
                                                                        "/imu", 1)]
    assert (first.start_us, first.cpu_us) == (200.0, 9.0)
    assert (second.start_us, second.wall_us, second.cpu_us) == (300.0, 30.0, 20.0)
    command = by_name[("plant_simulator", "/cmd", 0)]
    assert (command.start_us, command.end_us) == (900.0, 1200.0)  # its step, not the next
    assert [s.start_us for s in profile] == sorted(s.start_us for s in profile)
    assert step_length_us(events, skip_steps=5) == 1000.0
    shares = {n.node: n for n in node_shares(events, skip_steps=5)}
    assert list(shares) == ["plant_simulator", "state_estimator"]  # the chain's order
    assert shares["state_estimator"].callback_wall_us == pytest.approx(50 + 10 + 30)
    assert shares["state_estimator"].callback_cpu_us == pytest.approx(40 + 9 + 20)
    assert shares["state_estimator"].publish_wall_us == 0.0
    assert shares["plant_simulator"].publish_cpu_us == pytest.approx(8.0)


def test_the_report_has_the_table_and_the_figure(tmp_path: Path) -> None:
    _synthetic(tmp_path / "run" / "timeline")
    text = write_report(tmp_path / "run", skip_steps=5)
    assert "Typical step: 1000 us" in text
    assert "| 300 | 330 | 30 | 20 | state_estimator | callback /imu #2 | 24 |" in text
    assert "| plant_simulator | 300 | 116 | 10 | 8 |" in text  # callbacks CPU: median k
    assert (tmp_path / "run" / "timeline.md").read_text(encoding="utf-8") == text
    assert (tmp_path / "run" / "timeline.png").stat().st_size > 10_000


@pytest.mark.parametrize("row,expected", [
    ("timed,/clock,1,2,0,0", "kind='timed'"),
    ("publish,/clock,1,x,0,0", "must be integers"),
    ("publish,/clock,5,2,0,0", "end_ns=2 before start_ns=5"),
    ("publish,/clock,1,2,-1,0", "cpu_ns=-1"),
    ("publish,/clock,1,2,0", "5 fields: expected 6"),
])
def test_a_malformed_row_is_refused_with_its_line(tmp_path: Path, row: str,
                                                  expected: str) -> None:
    path = tmp_path / "plant_simulator.csv"
    path.write_text("kind,topic,start_ns,end_ns,cpu_ns,stamp_ns\npublish,/clock,1,2,0,0\n"
                    + row + "\n", encoding="utf-8")
    with pytest.raises(TimelineError, match=expected) as info:
        read_node_file(path)
    assert f"{path}:3" in str(info.value)


def test_missing_or_short_timelines_are_refused(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(TimelineError, match="no node timeline"):
        read_timeline(tmp_path)
    (tmp_path / "x.csv").write_text("a,b\n", encoding="utf-8")
    with pytest.raises(TimelineError, match="header"):
        read_timeline(tmp_path)
    _synthetic(tmp_path / "short", steps=10)
    with pytest.raises(TimelineError, match="10 steps .* expected at least 22"):
        step_profile(read_timeline(tmp_path / "short"), skip_steps=20)
    assert main(["timeline", str(tmp_path / "empty")]) == 2
    assert "no node timeline" in capsys.readouterr().err


def test_the_cli_prints_and_writes_the_report(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    _synthetic(tmp_path / "timeline")
    assert main(["timeline", str(tmp_path / "timeline"), "--out", str(tmp_path / "report"),
                 "--skip-steps", "5"]) == 0
    printed = capsys.readouterr().out
    assert "Typical step: 1000 us" in printed and "timeline.png" in printed
    assert (tmp_path / "report" / "timeline.png").exists()


def test_a_missed_sample_is_put_down_to_where_its_chain_fell_behind(tmp_path: Path) -> None:
    """A chain plant -> estimator -> controller -> plant whose messages carry their sample's
    stamp, 1 ms per step. Sample 10: the hop to the estimator 600 us late; 15: the plant's
    tick 400 us late; 20: the controller's work before its publish 800 us longer, of which
    700 before the next tick (the deadline: what comes after it does not make the miss);
    25: its chain went no further than the estimator (a newer sample overtook it); 30: the
    controller handled sample 29's state after sample 30's tick, which must not be taken
    for sample 30's. The controller's callback on the driver's request is an input it only
    joins: not on the chain, late as it may be."""
    plant, estimator, controller = [], [], []
    for k in range(40):
        stamp = 7_000_000_000 + k * 5_000_000  # sim time of sample k
        t = T0 + k * STEP_NS + (400_000 if k == 15 else 0)
        est = t + 100_000 + (600_000 if k == 10 else 0)
        ctl = est + 100_000 + (900_000 if k == 29 else 0)
        work = 100_000 + (800_000 if k == 20 else 0)
        plant += [("timer", "tick", t - 20_000, t + 60_000, 50_000),  # no stamp
                  ("publish", "/clock", t, t + 10_000, 8_000, stamp),
                  ("publish", "/vehicle/wheel_speeds", t + 20_000, t + 30_000, 8_000, stamp)]
        estimator += [("callback", "/vehicle/wheel_speeds", est, est + 60_000, 50_000, stamp),
                      ("publish", "/vehicle/state", est + 40_000, est + 50_000, 9_000, stamp)]
        driver = t + 50_000 + (900_000 if k in (10, 20) else 0)
        controller.append(("callback", "/driver/torque_request", driver, driver + 10_000,
                           9_000, stamp))
        if k != 25:
            controller += [("callback", "/vehicle/state", ctl, ctl + work + 20_000, 9_000, stamp),
                           ("publish", "/powertrain/torque_command", ctl + work,
                            ctl + work + 10_000, 9_000, stamp)]
            plant.append(("callback", "/powertrain/torque_command", ctl + work + 100_000,
                          ctl + work + 150_000, 40_000, stamp))
    for node, rows in (("plant_simulator", plant), ("state_estimator", estimator),
                       ("nmpc_controller", controller)):
        _write(tmp_path, node, sorted(rows, key=lambda r: r[2]))
    events = read_timeline(tmp_path)
    path = [(s.node, s.kind, s.topic) for s in critical_path(step_profile(events, 5))]
    assert path == [("plant_simulator", "publish", "/vehicle/wheel_speeds"),
                    ("state_estimator", "callback", "/vehicle/wheel_speeds"),
                    ("state_estimator", "publish", "/vehicle/state"),
                    ("nmpc_controller", "callback", "/vehicle/state"),
                    ("nmpc_controller", "publish", "/powertrain/torque_command"),
                    ("plant_simulator", "callback", "/powertrain/torque_command")]
    missed = [7_000_000_000 + k * 5_000_000 for k in (3, 10, 15, 20, 25, 30)]
    late = late_samples(events, missed, 1000.0, skip_steps=5)
    assert [(s.index, s.culprit, round(s.lost_us) if s.lost_us == s.lost_us else None)
            for s in late] == [
        (10, "state_estimator callback /vehicle/wheel_speeds", 600),
        (15, "tick", 400),
        (20, "nmpc_controller publish /powertrain/torque_command", 700),
        (25, "dropped after state_estimator publish /vehicle/state", None),
        (30, "tick", 0)]  # sample 3 is before skip_steps; 30 was on time all along
    assert round(late[1].tick_late_us) == 400 and late[0].tick_late_us == 0.0
    # no node ran from the tick's end to the estimator's late callback: 640 us in sample 10,
    # against 80 us (the hop into the plant's command callback) in a typical step; in 25
    # from the estimator's callback to the next tick's timer, in 30 step 29's late events
    # fill the hops but the last
    assert [round(s.still_us) for s in late] == [640, 80, 40, 820, 50]
    still = still_us(events, skip_steps=5)
    assert still.shape == (34,) and np.median(still) == 80.0
    text = format_late(late, 6, float(np.median(still)))
    assert text.startswith("Missed deadlines: 6; 5 after the first steps")
    assert "| tick | 2 | 200 | 400 | 65 |" in text
    assert "| dropped after state_estimator publish /vehicle/state | 1 | - | - | 820 |" in text
    assert text.rstrip().endswith(
        "In 0 of the 5 no node ran any callback or publish for more than 1000 us at a stretch "
        "while the sample's chain was under way (the machine not running the graph, or DDS "
        "not delivering); in the median step the longest such stretch is 80 us.")
    with pytest.raises(TimelineError, match="no plant_simulator callback on /powertrain"):
        critical_path([s for s in step_profile(events, 5) if s.node != "plant_simulator"])


def test_a_missed_sample_is_followed_along_the_branch_that_came_last_for_it(
        tmp_path: Path) -> None:
    """Two branches meet in the controller, as the map server's and the predictor's do
    without a delay: the map server's is the longer one in a typical step, and the
    controller's command goes out in its preview callback. In sample 10 the predictor's
    callback starts 800 us late, so the command goes out in the controller's callback on
    the prediction instead: the miss is the hop into the predictor, not the controller's
    work on the typical step's chain."""
    rows: dict[str, list[tuple]] = {n: [] for n in ("plant_simulator", "friction_map_server",
                                                    "state_predictor", "nmpc_controller")}
    for k in range(30):
        stamp = 7_000_000_000 + k * 5_000_000
        t = T0 + k * STEP_NS
        p = t + 100_000 + (800_000 if k == 10 else 0)  # the predictor's callback
        rows["plant_simulator"] += [
            ("publish", "/clock", t, t + 10_000, 8_000, stamp),
            ("publish", "/vehicle/wheel_speeds", t + 20_000, t + 30_000, 8_000, stamp)]
        rows["friction_map_server"] += [
            ("callback", "/vehicle/wheel_speeds", t + 100_000, t + 400_000, 250_000, stamp),
            ("publish", "/traction/friction_preview", t + 300_000, t + 310_000, 9_000, stamp)]
        rows["state_predictor"] += [
            ("callback", "/vehicle/wheel_speeds", p, p + 100_000, 90_000, stamp),
            ("publish", "/traction/predicted_state", p + 50_000, p + 60_000, 9_000, stamp)]
        last = p + 100_000 if k == 10 else t + 350_000  # the callback that completes the set
        rows["nmpc_controller"] += [
            ("callback", "/traction/predicted_state", p + 100_000, p + 120_000 + (
                100_000 if k == 10 else 0), 9_000, stamp),
            ("callback", "/traction/friction_preview", t + 350_000, t + 360_000 + (
                0 if k == 10 else 90_000), 9_000, stamp),
            ("publish", "/powertrain/torque_command", last + 50_000, last + 60_000, 9_000,
             stamp)]
        rows["plant_simulator"].append(("callback", "/powertrain/torque_command",
                                        last + 150_000, last + 200_000, 40_000, stamp))
    for node, node_rows in rows.items():
        _write(tmp_path, node, sorted(node_rows, key=lambda r: r[2]))
    events = read_timeline(tmp_path)
    path = [(s.node, s.topic) for s in critical_path(step_profile(events, 5))]
    assert path == [("plant_simulator", "/vehicle/wheel_speeds"),
                    ("friction_map_server", "/vehicle/wheel_speeds"),
                    ("friction_map_server", "/traction/friction_preview"),
                    ("nmpc_controller", "/traction/friction_preview"),
                    ("nmpc_controller", "/powertrain/torque_command"),
                    ("plant_simulator", "/powertrain/torque_command")]
    late = late_samples(events, [7_000_000_000 + 10 * 5_000_000], 1000.0, skip_steps=5)
    assert [(s.index, s.culprit, round(s.lost_us)) for s in late] == [
        (10, "state_predictor callback /vehicle/wheel_speeds", 800)]
