"""The V2X glue without processes: the controller's map-fallback mode, message conversions,
the demo's seed, the V2X topology."""

from __future__ import annotations

import math

import numpy as np
import pytest
from traction_msgs.msg import FrictionEstimate, TorqueCommand

from traction_control.control.command import MODES, TorqueCommand as CoreCommand
from traction_control.estimation.friction_estimator import FrictionEstimate as CoreEstimate
from traction_control.friction.arbiter import DEFAULT_SETTINGS, FrictionArbiter
from traction_control.friction.map import FrictionMap, FrictionSegment
from traction_control.friction.preview import FrictionPreview
from traction_control.graph.topology import (ALL_NODES, NODES, V2X_BRIDGE, expected_matches,
                                             graph, run_nodes)
from traction_control.analysis.trace import COLUMNS, Trace
from traction_control.graph.v2x import seed_observations, trace_summary
from traction_control.nodes import convert, topics, v2x_messages
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario


@pytest.mark.parametrize("configuration,expected", [("preview", "map-fallback"),
                                                    ("nmpc", "nmpc")])
def test_controller_reports_map_fallback_when_a_preview_configuration_is_refused(
        configuration: str, expected: str) -> None:
    arbiter = FrictionArbiter(DEFAULT_SETTINGS, file_map=None, v2x_expected=True)  # no map
    result = run(Setup.load(), load_scenario("step-mu"), configuration, arbiter=arbiter)
    modes = np.asarray(result.trace["mode"], dtype=int)
    assert set(modes) == {MODES.index(expected)}
    assert MODES.index("map-fallback") == 6 == TorqueCommand.MODE_MAP_FALLBACK


def test_map_fallback_crosses_the_edge_and_the_plant_applies_it() -> None:
    command = CoreCommand(1.0, 80.0, 100.0, "map-fallback", "ok", 0.002, 0)
    msg = convert.command_msg(command, convert.stamp(1.0), 3)
    assert msg.mode == TorqueCommand.MODE_MAP_FALLBACK
    assert convert.torque_command(msg).mode == "map-fallback"
    assert convert.command_problem(msg) == ""


def test_estimates_cross_the_edge_and_malformed_ones_are_named() -> None:
    estimates = (CoreEstimate(2.5, 3.25, 0.28, 0.31, 0.8, 0.12),
                 CoreEstimate(2.5, 3.25, 0.27, math.nan, 0.0, 0.02))
    preview = FrictionPreview(distances_m=np.zeros(3), mu=np.zeros((2, 3)),
                              sigma_ref=np.zeros((2, 3)), mu_now=np.array([0.3, 0.35]),
                              sigma_ref_now=np.array([0.05, 0.06]), dt_delay=0.0, dx_delay=0.0,
                              preview=False)
    msg = v2x_messages.estimate_msg(estimates, 4.5, preview, convert.stamp(2.5), 7)
    back = v2x_messages.estimate_sample(msg)
    assert back.estimates[0] == estimates[0]
    assert math.isnan(back.estimates[1].mu) and back.estimates[1].confidence == 0.0
    assert back.sigma_ref == (0.05, 0.06) and back.mu_assumed == (0.3, 0.35)
    assert back.slip_ratio == (0.12, 0.02) and back.speed_mps == 4.5
    assert v2x_messages.estimate_problem(msg) == ""
    assert "non-finite" in v2x_messages.estimate_problem(FrictionEstimate(speed=math.nan))
    assert "outside [0, 1]" in v2x_messages.estimate_problem(FrictionEstimate(confidence_left=2.0))


def test_seed_describes_the_map_in_pieces_the_cloud_accepts() -> None:
    step = seed_observations(load_scenario("step-mu").controller_map)
    assert step[0] == (0.0, 1.0, "both", 1.0)
    assert [(a, b) for a, b, _, _ in step[1:]] == [(1.0, 50.75), (50.75, 100.5), (100.5, 150.25),
                                                   (150.25, 200.0)]
    assert {(s, mu) for _, _, s, mu in step[1:]} == {("both", 0.3)}
    split = seed_observations(FrictionMap([FrictionSegment(0.0, 30.0, 0.3, 0.9)]))
    assert split == [(0.0, 30.0, "left", 0.3), (0.0, 30.0, "right", 0.9)]  # unknown beyond


def test_v2x_topology_adds_the_bridge_and_its_topics() -> None:
    assert run_nodes() == NODES and run_nodes(v2x=True) == ALL_NODES == NODES + (V2X_BRIDGE,)
    matches = expected_matches(v2x=True)
    assert matches[V2X_BRIDGE] == {f"pub {topics.V2X_FRICTION_MAP}": 1,
                                   f"pub {topics.V2X_STATUS}": 1,
                                   f"sub {topics.FRICTION_ESTIMATE}": 1}
    assert matches["friction_map_server"][f"sub {topics.V2X_STATUS}"] == 1
    assert expected_matches() == expected_matches(v2x=False)
    assert V2X_BRIDGE not in expected_matches()
    names = [t.name for t in graph(v2x=True)]
    assert len(names) == len(set(names)) == len(graph()) + 2


def test_trace_summary_counts_modes_and_skips_rows_without_a_command() -> None:
    trace = Trace()
    for mode, torque_mod, position in ((2, 100.0, 0.2), (math.nan, math.nan, 0.3),
                                       (2, 80.0, 0.4), (6, 70.0, 0.5)):
        row = dict.fromkeys(COLUMNS, 0.0)
        row.update(mode=mode, torque_mod_nm=torque_mod, torque_driver_nm=100.0,
                   position_m=position)
        trace.append(**row)
    assert trace_summary(trace) == {"steps_preview": 2, "steps_map-fallback": 1,
                                    "first_reduction_m": 0.4}
