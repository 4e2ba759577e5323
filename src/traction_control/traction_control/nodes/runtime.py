"""The ``main()`` shape every node shares (Jazzy): init, build, spin, clean up.

``--help`` (before ``--ros-args``) prints the node's description, topics and parameter table
and exits 0 without starting ROS. A node whose parameters or configuration files are refused
prints the reason, naming the parameter or field, and exits with status 2.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from traction_control.errors import TractionError
from traction_control.nodes.params import describe
from traction_control.sched_fifo import SchedFifoError, held_report, run_process_fifo

EXIT_CONFIG_ERROR = 2


def make_executor() -> Executor:
    """The executor nodes spin in: rclpy's EventsExecutor (about half the CPU time of the
    SingleThreadedExecutor per message here), or ``TRACTION_EXECUTOR=single`` for that one.

    Both are spun with ``spin_once`` in a loop that ends on shutdown (Ctrl-C, SIGTERM): the
    EventsExecutor's own ``spin()`` neither fired steady-clock timers nor ended on signals
    in rclpy 7.1.6.
    """
    if os.environ.get("TRACTION_EXECUTOR", "events") == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_for(executor: Executor, seconds: float, slice_s: float = 0.05) -> None:
    """Process ``executor``'s callbacks for ``seconds`` of wall time, waiting at most
    ``slice_s`` at a time (so that Ctrl-C stays responsive)."""
    deadline = time.monotonic() + seconds
    while (remaining := deadline - time.monotonic()) > 0:
        executor.spin_once(timeout_sec=min(remaining, slice_s))


def help_text(node_class: type[Node], executable: str, node_name: str | None = None) -> str:
    """Usage, the class docstring and the parameter table of a node (named ``node_name``,
    by default as its executable)."""
    name = node_name or executable
    doc = (node_class.__doc__ or "").strip()
    specs = getattr(node_class, "PARAMETERS", ())
    return (f"usage: ros2 run traction_control {executable} [--ros-args --params-file "
            f"config/traction_control.yaml -p {name}:NAME:=VALUE ...]\n\n{doc}\n\n"
            f"Parameters of {name} (-p {name}:NAME:=VALUE overrides the file's {name} "
            f"section; plain -p NAME:=VALUE only its /** section):\n{describe(specs)}\n")


def schedule(nodes: Sequence[Node]) -> None:
    """Run this process under the highest ``sched_fifo_priority`` its nodes ask for (all
    threads, :func:`traction_control.sched_fifo.run_process_fifo`), once they are built;
    each node reports the outcome on /diagnostics as ``scheduling``, and a refusal is logged
    while the nodes run on."""
    tables = [getattr(n, "params", {}) for n in nodes]
    asked = [int(t["sched_fifo_priority"]) for t in tables if "sched_fifo_priority" in t]
    priority = max(asked, default=0)
    report = "system default"
    if priority > 0:
        try:
            run_process_fifo(priority)
            report = held_report(priority)
        except SchedFifoError as exc:
            report = f"refused: {exc}"
            nodes[0].get_logger().warning(str(exc))
    for node in nodes:
        diag = getattr(node, "diag", None)
        if diag is not None:
            diag.values["scheduling"] = report


def _stop_between_callbacks() -> threading.Event:
    """From now on Ctrl-C and SIGTERM set the returned event instead of raising inside
    whatever callback runs (rclpy's handler raises KeyboardInterrupt there, which can cut a
    callback in half and logs it as FATAL): the spin loop ends at the next callback
    boundary, within its 0.1 s wait. Before this, while the nodes are built, a signal still
    interrupts at once."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    return stop


def write_timeline(node: Node) -> None:
    """Write ``node``'s timeline (parameter ``timeline_dir``), if it keeps one."""
    timeline = getattr(getattr(node, "diag", None), "timeline", None)
    if timeline is None:
        return
    try:
        path = timeline.write()
    except OSError as exc:  # the node still shuts down (and the plant writes its outputs)
        node.get_logger().error(f"timeline: cannot write {timeline.path}: {exc}")
        return
    node.get_logger().info(f"timeline: {len(timeline)} events in {path}"
                           + (f", {timeline.dropped} past the limit not kept"
                              if timeline.dropped else ""))


def run_node(node_class: type[Node], executable: str,
             args: Sequence[str] | None = None) -> int:
    """Run one node until Ctrl-C or shutdown; returns the exit status."""
    return run_nodes((node_class,), executable, args)


def run_nodes(node_classes: Sequence[type[Node]], executable: str,
              args: Sequence[str] | None = None, *, summary: str = "",
              names: Sequence[str] = ()) -> int:
    """Run ``node_classes`` in this one process, spun by one executor, until Ctrl-C or
    shutdown; returns the exit status. ``summary`` heads the help of several nodes,
    ``names`` are their node names there (default: the executable's)."""
    argv = list(sys.argv if args is None else args)
    if {"-h", "--help"} & set(remove_ros_args(argv)[1:]):
        if summary:
            print(f"{summary}\n")
        for i, node_class in enumerate(node_classes):
            print(help_text(node_class, executable, names[i] if i < len(names) else None))
        return 0
    rclpy.init(args=argv)
    nodes: list[Node] = []
    try:
        executor = make_executor()
        for node_class in node_classes:
            nodes.append(node_class())  # type: ignore[call-arg]  # each names itself
            executor.add_node(nodes[-1])
        schedule(nodes)
        stop = _stop_between_callbacks()
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except TractionError as exc:
        print(f"{executable}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_CONFIG_ERROR
    finally:
        for node in nodes:
            write_timeline(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
