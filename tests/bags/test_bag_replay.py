"""``traction replay``: a bag's messages and /clock go out with their timing; its inputs,
replayed into a fresh controller (lockstep, same configuration), give the recorded commands."""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections import defaultdict
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from graph_scenarios import delayed_step_mu, gnss_step_mu
from traction_control.bags.messages import message_class
from traction_control.bags.parts import part
from traction_control.bags.reader import open_bag
from traction_control.graph.demo import run_configuration
from traction_control.graph.domains import DomainLease
from traction_control.graph.session import GraphSpec, isolated_environment
from traction_control.nodes import topics
from traction_control.sim.scenario import load_scenario


def _traction(venv_bin: Path, *args: str, env: dict[str, str] | None = None,
              timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(venv_bin / "traction"), *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_inputs_replayed_into_a_fresh_controller_give_the_recorded_commands(
        recorded_run, venv_bin: Path, tmp_path: Path) -> None:
    started = time.monotonic()
    done = _traction(venv_bin, "replay", str(recorded_run.bag), "--inputs-for", "controller",
                     "--out", str(tmp_path))
    rerun_s = time.monotonic() - started
    assert done.returncode == 0, done.stderr + done.stdout
    result = json.loads((tmp_path / "compare.json").read_text())["topics"]
    commands = result[topics.TORQUE_COMMAND]
    assert commands["steps_compared"] == commands["steps_recorded"] == recorded_run.steps
    assert commands["identical_steps"] == recorded_run.steps
    assert commands["fields"]["torque_mod"] == {"max_abs": 0.0, "median_abs": 0.0,
                                                "differing_steps": 0}
    assert commands["fields"]["mode"]["max_abs"] == 0.0
    plans = result[topics.CONTROLLER_DEBUG]
    assert plans["identical_steps"] == recorded_run.steps  # the whole plan, every step
    assert "solve_time" not in commands["fields"]          # wall time: differs by nature
    assert (tmp_path / "compare.png").stat().st_size > 10_000
    assert "torque_mod | 0 | 0 | 0" in (tmp_path / "compare.md").read_text()
    print(f"re-run of the controller on {recorded_run.steps} steps: {rerun_s:.1f} s")


def test_the_predictor_replayed_on_its_inputs_gives_the_recorded_predictions(
        recorded_run, venv_bin: Path, tmp_path: Path) -> None:
    """Without a delay the predictor's inputs are the estimate and the commands (and
    /clock): no preview is replayed to it, and every prediction is the recorded one."""
    assert topics.FRICTION_PREVIEW not in part("predictor").inputs
    done = _traction(venv_bin, "replay", str(recorded_run.bag), "--inputs-for", "predictor",
                     "--out", str(tmp_path), "--quiet")
    assert done.returncode == 0, done.stderr + done.stdout
    predicted = json.loads((tmp_path / "compare.json").read_text())["topics"][
        topics.PREDICTED_STATE]
    assert predicted["steps_compared"] == predicted["identical_steps"] == recorded_run.steps


def _rerun(venv_bin: Path, tmp_path: Path, part_name: str) -> dict:
    """``traction replay`` of ``tmp_path/run/bag`` into ``part_name``; its comparison per
    topic."""
    done = _traction(venv_bin, "replay", str(tmp_path / "run" / "bag"), "--inputs-for",
                     part_name, "--out", str(tmp_path / "rerun"), "--quiet")
    assert done.returncode == 0, done.stderr + done.stdout
    return json.loads((tmp_path / "rerun" / "compare.json").read_text())["topics"]


def test_a_delayed_runs_predictor_is_replayed_with_the_recorded_previews(
        venv_bin: Path, tmp_path: Path) -> None:
    """With a 40 ms delay the predictor integrates with the friction under the wheels, so
    its re-run needs the recorded previews too: the re-run finds that in the bag's run
    information (the scenario), replays them, and gives every recorded prediction."""
    assert topics.FRICTION_PREVIEW in part("predictor", delay=True).inputs
    spec = GraphSpec("preview", scenario=delayed_step_mu(tmp_path), record=True)
    metrics = run_configuration(spec, tmp_path / "run")
    predicted = _rerun(venv_bin, tmp_path, "predictor")[topics.PREDICTED_STATE]
    assert predicted["steps_compared"] == predicted["identical_steps"] == metrics["steps"]
    assert predicted["fields"]["dt_delay"]["max_abs"] == 0.0


def test_a_run_with_gnss_replays_its_fixes_into_the_estimator(venv_bin: Path,
                                                              tmp_path: Path) -> None:
    """The fixes and velocities are recorded with the sensors; the estimator re-run on them
    gives every recorded estimate, the corrections of S and V included."""
    scenario = gnss_step_mu(tmp_path)
    metrics = run_configuration(GraphSpec("preview", scenario=scenario, record=True),
                                tmp_path / "run")
    with open_bag(tmp_path / "run" / "bag") as bag:
        counts = [bag.topics[t].count for t in (topics.GNSS_FIX, topics.GNSS_VELOCITY)]
    assert counts == [round(10.0 * load_scenario(scenario).duration_s)] * 2  # 10 Hz
    state = _rerun(venv_bin, tmp_path, "estimator")[topics.VEHICLE_STATE]
    assert state["steps_compared"] == state["identical_steps"] == metrics["steps"]


def test_sensors_and_driver_replayed_into_the_stack_give_every_recorded_output(
        recorded_run, venv_bin: Path, tmp_path: Path) -> None:
    """Estimator, map server, predictor and controller, fed the recorded sensors, driver
    request and /clock: estimate, preview, prediction and command equal the recorded ones."""
    done = _traction(venv_bin, "replay", str(recorded_run.bag), "--inputs-for", "stack",
                     "--out", str(tmp_path), "--quiet")
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "compare.json").read_text())["topics"]
    for topic in (topics.VEHICLE_STATE, topics.FRICTION_PREVIEW, topics.PREDICTED_STATE,
                  topics.TORQUE_COMMAND, topics.CONTROLLER_DEBUG):
        assert result[topic]["steps_compared"] == recorded_run.steps, topic
        assert result[topic]["identical_steps"] == recorded_run.steps, topic
    assert result[topics.FRICTION_MAP]["identical_steps"] == 1


def test_a_changed_stack_shows_where_its_commands_differ(recorded_run, venv_bin: Path,
                                                         tmp_path: Path) -> None:
    """The recorded preview drive re-run as the non-preview NMPC: it reacts on the boards
    only, so its commands differ from the recorded ones there and not at the dry launch."""
    done = _traction(venv_bin, "replay", str(recorded_run.bag), "--inputs-for", "stack",
                     "--configuration", "nmpc", "--out", str(tmp_path), "--quiet")
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "compare.json").read_text())["topics"]
    torque = result[topics.TORQUE_COMMAND]["fields"]["torque_mod"]
    assert result[topics.TORQUE_COMMAND]["steps_compared"] == recorded_run.steps
    assert torque["max_abs"] > 50.0                               # [N m]
    assert 0 < torque["differing_steps"] < recorded_run.steps
    assert result[topics.VEHICLE_STATE]["identical_steps"] == recorded_run.steps  # open loop
    assert result[topics.TORQUE_COMMAND]["fields"]["mode"]["max_abs"] == 1.0  # 2 vs 1


class _Listener:
    """A subscriber to every topic of a bag on one domain, keeping what arrives, raw."""

    def __init__(self, domain_id: int, bag_topics: dict[str, str]) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("replay_listener", context=self.context)
        self.received: dict[str, list[tuple[float, bytes]]] = defaultdict(list)
        for topic, msgtype in bag_topics.items():
            latched = topic == topics.FRICTION_MAP
            profile = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT
                                 if topic == topics.CLOCK else ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                                 else DurabilityPolicy.VOLATILE)
            self.node.create_subscription(
                message_class(msgtype), topic,
                lambda data, t=topic: self.received[t].append((time.monotonic(), data)),
                profile, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def test_replay_publishes_every_message_and_clock_with_the_recorded_timing(
        recorded_run, venv_bin: Path) -> None:
    with open_bag(recorded_run.bag) as bag:
        bag_topics = {t: i.msgtype for t, i in bag.topics.items() if t != topics.DIAGNOSTICS}
        counts = {t: bag.topics[t].count for t in bag_topics}
        in_bag = sum(counts.values())
        recorded = [m.data for m in bag.messages([topics.TORQUE_COMMAND])]
        clock_span_s = (max(m.timestamp_ns for m in bag.messages([topics.CLOCK]))
                        - min(m.timestamp_ns for m in bag.messages([topics.CLOCK]))) / 1e9
    with DomainLease() as lease:
        listener = _Listener(lease.domain_id, bag_topics)
        try:
            done = _traction(venv_bin, "replay", str(recorded_run.bag), "--rate", "2",
                             "--delay", "3", "--topics", *bag_topics,
                             env=isolated_environment(lease.domain_id), timeout=120)
            time.sleep(0.5)
        finally:
            listener.close()
    assert done.returncode == 0, done.stderr
    assert f"replayed {in_bag} messages" in done.stdout  # every message of the bag went out
    assert ", 3 s of it the wait for subscribers" in done.stdout  # the wall time says so
    assert "not acknowledged" not in done.stderr  # it waited for the last acknowledgements
    for topic in bag_topics:
        # one a step, the latched map once; no fixes: this scenario's car has no receiver
        expected = {topics.FRICTION_MAP: 1, topics.GNSS_FIX: 0,
                    topics.GNSS_VELOCITY: 0}.get(topic, recorded_run.steps)
        assert counts[topic] == expected, topic
        if topic == topics.CLOCK:  # best effort, as the plant publishes it: DDS may drop one
            # under load (seen once in a fresh clone: 4840 of 4841 messages arrived)
            assert 0.98 * expected <= len(listener.received[topic]) <= expected, topic
        else:  # reliable: every one
            assert len(listener.received[topic]) == expected, topic
    assert [data for _, data in listener.received[topics.TORQUE_COMMAND]] == recorded
    arrivals = [t for t, _ in listener.received[topics.CLOCK]]
    assert 2.1 < clock_span_s < 2.3  # [s] the bag is stamped in sim time: the 2.2 s drive
    # rate 2: the 2.2 s drive goes out in about 1.1 s of wall time
    assert 0.9 * clock_span_s / 2 <= arrivals[-1] - arrivals[0] <= clock_span_s / 2 + 0.5
