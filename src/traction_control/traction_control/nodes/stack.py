"""``traction_stack``: the vehicle stack's four nodes in one process, spun by one executor.

``state_estimator``, ``friction_map_server``, ``state_predictor`` and ``nmpc_controller``
run here exactly as their own executables do (names, parameters, topics, QoS,
``/diagnostics``); they still talk to each other over DDS, but share one process and one
executor instead of four, which saves the processes' wake-ups and context switches on a
small vehicle PC. The plant (or the car) and the V2X bridge stay separate processes.

    ros2 run traction_control traction_stack --ros-args --params-file config/traction_control.yaml
"""

from __future__ import annotations

import sys
from typing import Sequence

from traction_control.nodes.friction_map_server import FrictionMapServer
from traction_control.nodes.nmpc_controller import NmpcController
from traction_control.nodes.state_estimator import StateEstimator
from traction_control.nodes.state_predictor import StatePredictor

STACK = (StateEstimator, FrictionMapServer, StatePredictor, NmpcController)
"""The composed nodes, in the graph's order (their names: topology.NODES without the plant)."""


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control traction_stack``."""
    from traction_control.graph.topology import STACK_NODES
    from traction_control.nodes.runtime import run_nodes
    return run_nodes(STACK, "traction_stack", args, summary=(__doc__ or "").strip(),
                     names=STACK_NODES)


if __name__ == "__main__":
    sys.exit(main())
