"""The graph's timeline (``traction demo --timeline``): five node processes time their
callbacks and publishes on the machine's one monotonic clock; every step's events line up
in the order of the chain, and timing them changes no number of the run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from traction_control.analysis.timeline import read_timeline, step_profile
from traction_control.analysis.trace import Trace
from traction_control.graph.demo import run_configuration
from traction_control.graph.session import GraphSpec
from traction_control.graph.topology import NODES
from traction_control.nodes import topics
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

# one step's two chains: (node, kind, topic), each once per step, in this order; without a
# delay the predictor does not wait for the preview, and the two branches meet in the
# controller
SAMPLE = (("plant_simulator", "publish", topics.CLOCK),
          ("plant_simulator", "publish", topics.POWERTRAIN_STATE),
          ("state_estimator", "callback", topics.POWERTRAIN_STATE),
          ("state_estimator", "publish", topics.VEHICLE_STATE))
COMMAND = (("nmpc_controller", "publish", topics.TORQUE_COMMAND),
           ("plant_simulator", "callback", topics.TORQUE_COMMAND))
CHAINS = (SAMPLE + (("friction_map_server", "callback", topics.VEHICLE_STATE),
                    ("friction_map_server", "publish", topics.FRICTION_PREVIEW),
                    ("nmpc_controller", "callback", topics.FRICTION_PREVIEW)) + COMMAND,
          SAMPLE + (("state_predictor", "callback", topics.VEHICLE_STATE),
                    ("state_predictor", "publish", topics.PREDICTED_STATE),
                    ("nmpc_controller", "callback", topics.PREDICTED_STATE)) + COMMAND)
LINKS = tuple(dict.fromkeys(CHAINS[0] + CHAINS[1]))


def test_every_step_of_the_lockstep_graph_is_timed_in_the_order_of_the_chain(
        tmp_path: Path) -> None:
    spec = GraphSpec("preview", mode="lockstep", scenario="step-mu", timeline=True)
    out = tmp_path / "preview"
    metrics = run_configuration(spec, out)
    steps = metrics["steps"]
    assert sorted(p.stem for p in (out / "timeline").glob("*.csv")) == sorted(NODES)
    events = read_timeline(out)
    starts = {link: np.array([e.start_ns for e in events if (e.node, e.kind, e.topic) == link])
              for link in LINKS}
    assert {link: len(s) for link, s in starts.items()} == {link: steps for link in LINKS}
    # in every step, each link of either chain starts after the one before it, and the
    # step's command reaches the plant before the next step's /clock
    # each link's message of a step carries the step's sample stamp, /clock's included
    stamps = {link: [e.stamp_ns for e in events if (e.node, e.kind, e.topic) == link]
              for link in LINKS}
    assert all(stamps[link] == stamps[SAMPLE[0]] for link in LINKS)
    step_ns = round(Setup.load().controller.horizon.step_s * 1e9)
    assert set(np.diff(stamps[SAMPLE[0]])) == {step_ns}
    for chain in CHAINS:
        order = np.vstack([starts[link] for link in chain])
        assert (np.diff(order, axis=0) > 0).all()
    assert (starts[SAMPLE[0]][1:] > starts[COMMAND[-1]][:-1]).all()
    # a thread's CPU time within the wall time over the run (not for every event: the
    # thread CPU clock is the scheduler's, see nodes/timeline.py)
    assert sum(e.cpu_ns for e in events) <= sum(e.end_ns - e.start_ns for e in events)
    assert all(e.cpu_ns >= 0 for e in events)
    # the typical step has the chain in the same order
    profile = {(s.node, s.kind, s.topic): s for s in step_profile(events) if s.occurrence == 0}
    for chain in CHAINS:
        assert [profile[link].start_us for link in chain] == \
            sorted(profile[link].start_us for link in chain)
    text = (out / "timeline.md").read_text(encoding="utf-8")
    assert text.startswith("Typical step: ") and (out / "timeline.png").exists()
    # timing the nodes changed nothing: the in-process run's trace, to the bit
    reference = run(Setup.load(), load_scenario("step-mu"), "preview").trace
    graph = Trace.read_csv(out / "trace.csv")
    for column in reference.arrays():
        if column != "solve_ms":
            np.testing.assert_array_equal(graph[column], reference[column], err_msg=column)
