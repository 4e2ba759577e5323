"""What a bag records, and the parts of the graph whose inputs can be replayed.

Both are read from the graph's topology (:func:`traction_control.graph.topology.graph`): the
recorder records every topic of the graph by default; a part is a set of the stack's nodes,
its inputs are the topics its nodes subscribe to that none of them publishes (``/clock``
included; the preview for the predictor only when it integrates over a delay), its outputs
the topics they publish (``/diagnostics`` left out).
"""

from __future__ import annotations

import dataclasses

from traction_control.errors import BagError
from traction_control.graph.topology import graph
from traction_control.nodes import topics

# The vehicle stack: every node but the plant simulator (which is the car).
STACK = ("state_estimator", "friction_map_server", "state_predictor", "nmpc_controller")
PARTS: dict[str, tuple[str, ...]] = {
    "controller": ("nmpc_controller",),
    "estimator": ("state_estimator",),
    "predictor": ("state_predictor",),
    "map_server": ("friction_map_server",),
    "stack": STACK,
}
NOT_COMPARED = (topics.DIAGNOSTICS,)


def graph_topics() -> dict[str, str]:
    """Every topic of the graph, the V2X bridge's included, and its type (what ``traction
    record`` records by default; a topic nobody publishes is simply not recorded)."""
    return {t.name: t.type for t in graph(v2x=True)}


@dataclasses.dataclass(frozen=True)
class Part:
    """A part of the graph, re-run on a bag's inputs.

    Attributes:
        name: the part's name (a key of :data:`PARTS`).
        nodes: its nodes (executables of traction_control).
        inputs: topic -> type of what it subscribes to from outside.
        outputs: topic -> type of what it publishes.
        subscribers: input topic -> how many of its nodes subscribe to it.
    """

    name: str
    nodes: tuple[str, ...]
    inputs: dict[str, str]
    outputs: dict[str, str]
    subscribers: dict[str, int]


def part(name: str, delay: bool = False) -> Part:
    """The part called ``name``; ``delay``: the run's predictor integrates over a delay
    (:func:`traction_control.graph.topology.graph`).

    Raises:
        BagError: no such part (the message lists them).
    """
    nodes = PARTS.get(name)
    if nodes is None:
        raise BagError(f"part {name!r}: expected one of {sorted(PARTS)}")
    inside = set(nodes)
    topology = graph(delay=delay)
    published = {t.name for t in topology if inside & set(t.publishers)}
    inputs, subscribers = {}, {}
    for t in topology:
        count = len(inside & set(t.subscribers))
        if count and t.name not in published:
            inputs[t.name] = t.type
            subscribers[t.name] = count
    outputs = {t.name: t.type for t in topology
               if inside & set(t.publishers) and t.name not in NOT_COMPARED}
    return Part(name=name, nodes=nodes, inputs=inputs, outputs=outputs, subscribers=subscribers)
