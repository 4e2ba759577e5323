"""The ``traction`` command: experiments, sweeps, the demo, benchmarks, the cloud service.

Every sub-command has ``--help``. Errors in the user's input (a malformed scenario or
configuration) end the command with exit status 2 and a message naming the field; a file
that cannot be read or written, with exit status 1 and the operating system's reason.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

from traction_control.argtypes import int_between, positive_float, positive_int
from traction_control.control.settings import CONFIGURATIONS, PRESETS, SOLVERS
from traction_control.cpu_latency import MAX_US
from traction_control.errors import TractionError


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", choices=PRESETS, default=None,
                        help="Table 1 settings (default: controller.yaml's choice)")
    parser.add_argument("--solver", choices=SOLVERS, default=None,
                        help="fast (default: compiled RTI), rti (the same through CasADi) "
                             "or ipopt (converged reference)")


def _out_dir(args: argparse.Namespace) -> Path:
    """``--out``, made now: a directory that cannot be made fails before the work, not after."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _cmd_sim(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from traction_control.sim.experiment import Setup, run, write_run
    from traction_control.sim.scenario import load_scenario

    setup = Setup.load(preset=args.preset, solver=args.solver)
    scenario = load_scenario(args.scenario)
    out = _out_dir(args)
    with tqdm(total=100, desc=f"{scenario.name} {args.controller}", unit="%",
              disable=args.quiet) as bar:
        def progress(frac: float) -> None:
            done = round(frac * 100)
            if done != bar.n:  # once a per cent, not every step (60 000 on a long drive)
                bar.n = done
                bar.refresh()
        result = run(setup, scenario, args.controller, progress=progress)
    metrics = write_run(result, out, extra={"preset": setup.controller.preset,
                                            "solver": setup.controller.solver.kind})
    if not args.quiet:
        keys = ("peak_slip_fr", "rmse_slip_fr", "peak_slip_fr_low_mu", "mean_accel_low_mu_mps2",
                "distance_m", "position_error_max_m", "final_speed_mps", "solve_ms_median",
                "solve_ms_max", "solver_failures")
        for key in keys:
            print(f"{key:28s} {metrics[key]}")
        print(f"wrote {args.out}/metrics.json, trace.csv, fig3.png, estimation.png")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    out = _out_dir(args)
    from traction_control.analysis.sweep import run_sweep

    rows = run_sweep(out, scenario_name=args.scenario, preset=args.preset, solver=args.solver,
                     workers=args.workers, show_progress=not args.quiet)
    print(f"{len(rows)} cases; wrote {args.out}/sweep.csv, fig5_nmpc.png, fig5_preview.png, "
          "fig6.png, fig7.png")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.v2x and args.inprocess:
        raise TractionError("demo: --v2x runs the v2x_bridge node: it needs the node graph, "
                            "not --inprocess")
    if args.timeline and args.inprocess:
        raise TractionError("demo: --timeline times the nodes' callbacks: it needs the node "
                            "graph, not --inprocess")
    if args.sched_fifo_priority and args.inprocess:
        raise TractionError("demo: --sched-fifo-priority is for the node graph, not "
                            "--inprocess")
    latency = args.cpu_wakeup_latency_us
    if latency is not None and (args.inprocess or not -1 <= latency <= MAX_US):
        raise TractionError(f"demo: --cpu-wakeup-latency-us {latency}: expected -1 (the "
                            f"system's setting) or 0 to {MAX_US} us, for the node graph "
                            "(not --inprocess)")
    out = _out_dir(args)
    if args.inprocess:
        from traction_control.sim.demo import run_demo

        run_demo(out, show_progress=not args.quiet)
        return 0
    from traction_control.graph.demo import run_graph_demo

    run_graph_demo(out, mode=args.mode, configurations=tuple(args.configurations),
                   preset=args.preset, show_progress=not args.quiet, v2x=args.v2x,
                   record=not args.no_record, composed=args.composed,
                   cpu_wakeup_latency_us=args.cpu_wakeup_latency_us,
                   sched_fifo_priority=args.sched_fifo_priority, timeline=args.timeline)
    print(f"wrote {args.out}/report.md, fig3_compare.png and per configuration metrics.json, "
          "trace.csv, fig3.png, estimation.png")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    out = _out_dir(args)
    from traction_control.analysis.bench import format_table, run_bench

    graph = None
    if not args.no_graph:
        try:
            from traction_control.graph.bench import graph_bench
        except ImportError as exc:
            print(f"traction bench: the ROS graph figures are skipped ({exc})", file=sys.stderr)
        else:
            def graph() -> dict[str, Any]:
                return graph_bench(realtime_s=args.realtime_s, work_dir=out / "graph")
    bench = run_bench(out, min_steps=args.steps, graph=graph,
                      realtime_timing=out / "graph" / "realtime" / "timing.csv",
                      show_progress=not args.quiet)
    print(format_table(bench))
    print(f"wrote {args.out}/bench.json and bench.png")
    return 0


def _cmd_timeline(args: argparse.Namespace) -> int:
    from traction_control.analysis.timeline import write_report

    run = Path(args.run)
    out = Path(args.out) if args.out else run
    print(write_report(run, out, skip_steps=args.skip_steps), end="")
    print(f"wrote {out}/timeline.md and timeline.png")
    return 0


def _cmd_fleet(args: argparse.Namespace) -> int:
    out = _out_dir(args)
    from traction_control.cloud.fleet import run_fleet

    rows = run_fleet(out, vehicles=args.vehicles, scenario_name=args.scenario,
                     show_progress=not args.quiet)
    for row in rows:
        print(f"{row['vehicle']:8s} map segments {row['map_segments']:3d}  peak slip FR on low mu "
              f"{row['peak_slip_fr_low_mu']:.3f}  mean accel {row['mean_accel_low_mu_mps2']:.2f} "
              f"m/s^2  uploaded {row['uploaded']} (accepted {row['accepted']})")
    print(f"wrote {args.out}/fleet.json, fleet_peak_slip.png and veh-*/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``traction``."""
    parser = argparse.ArgumentParser(
        prog="traction", description="Preview-based NMPC traction control: experiments, "
        "sweeps, the ROS 2 demo, benchmarks and the V2X cloud friction service.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("sim", help="run one scenario in one configuration, in process",
                       description="Run a scenario (config/scenarios/NAME.yaml or a path) with "
                       "one controller configuration in one process; write metrics.json, "
                       "trace.csv and a Fig. 3 style plot.")
    p.add_argument("--scenario", default="step-mu", help="scenario name or YAML path")
    p.add_argument("--controller", choices=CONFIGURATIONS, default="preview")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    _add_common(p)
    p.set_defaults(func=_cmd_sim)

    p = sub.add_parser("sweep", help="Fig. 5-7 sensitivity to tau and delay",
                       description="Run the step-mu scenario for every combination of tau in "
                       "{20, 60, 100, 140} ms and delay in {0, 20, 40, 60} ms with nmpc, "
                       "preview-nocomp and preview, in parallel; write sweep.csv and figures.")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--scenario", default="step-mu", help="scenario name or YAML path")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_common(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("demo", help="the step-mu experiment through the ROS 2 node graph",
                       description="Start every node as its own process and run the step-mu "
                       "experiment through the graph for each configuration; write per "
                       "configuration metrics.json, trace.csv, fig3.png and estimation.png, a "
                       "comparison plot and report.md. --inprocess: the in-process demo "
                       "instead (passive, nmpc, preview, preview-nocomp with both presets).")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep (deterministic, default) or realtime (wall-clock rates)")
    p.add_argument("--configurations", nargs="+", choices=CONFIGURATIONS,
                   default=["passive", "nmpc", "preview"], metavar="CONFIGURATION",
                   help="configurations to run (default: passive nmpc preview)")
    p.add_argument("--preset", choices=PRESETS, default=None,
                   help="Table 1 settings (default: controller.yaml's choice)")
    p.add_argument("--inprocess", action="store_true",
                   help="run the in-process demo (no ROS) instead of the node graph")
    p.add_argument("--v2x", action="store_true",
                   help="the friction map from a real cloud service process (loopback, signed "
                   "maps, seeded with the scenario's friction) through the v2x_bridge node "
                   "instead of the file; the report compares with the file-map runs")
    p.add_argument("--no-record", action="store_true",
                   help="do not record a bag of each run (default: DIR/<configuration>/bag)")
    p.add_argument("--composed", action="store_true",
                   help="run the estimator, map server, predictor and controller as one "
                        "traction_stack process (one executor) instead of four")
    p.add_argument("--cpu-wakeup-latency-us", type=int, default=None, metavar="US",
                   help="nmpc_controller holds this CPU wake-up latency limit while it runs "
                        "(Linux PM QoS, needs write access to /dev/cpu_dma_latency); 0 keeps "
                        "idle CPUs polling, which speeds up every node's wake-up")
    p.add_argument("--sched-fifo-priority", type=int_between(0, 99), default=0, metavar="P",
                   help="every node process's threads under SCHED_FIFO at priority P (1-99; "
                        "needs root or CAP_SYS_NICE; 50 as ros2_control's controller "
                        "manager); 0, the default: the system's scheduling")
    p.add_argument("--timeline", action="store_true",
                   help="every node notes the start, end and CPU time of its callbacks and "
                        "publishes (DIR/<configuration>/timeline/); each run gets "
                        "timeline.md and timeline.png, its typical step node by node")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("fleet", help="K vehicles teach one cloud service the road",
                       description="Start a cloud friction service (loopback) with an empty "
                       "map; drive K vehicles one after another through the scenario with the "
                       "preview controller; each fetches the signed map, drives, and uploads "
                       "what its wheels felt. Writes per-vehicle results and a peak-slip plot.")
    p.add_argument("--vehicles", type=positive_int, default=4, help="number of vehicles (>= 1)")
    p.add_argument("--scenario", default="step-mu", help="scenario name or YAML path")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_fleet)

    p = sub.add_parser("bench", help="solver step times, quality and closed-loop speed",
                       description="Measure the fast RTI against the converged reference "
                       "(IPOPT) on the step-mu scenario for both presets, the in-process loop "
                       "and the ROS graph (lockstep and realtime); write bench.json, bench.png "
                       "(the step times, the closed loop's runs and the realtime latency "
                       "against the goals) and print a table with the goals met or missed. "
                       "Each graph run's "
                       "output (metrics, trace, timing, diagnostics, logs) is kept in "
                       "OUT/graph/.")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--steps", type=positive_int, default=1000,
                   help="control steps per solver and preset")
    p.add_argument("--realtime-s", type=positive_float, default=60.0,
                   help="length of the realtime run")
    p.add_argument("--no-graph", action="store_true", help="skip the ROS graph figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("timeline", help="one step of a graph run, node by node",
                       description="Read the node timelines of a graph run (traction demo "
                       "--timeline, or the nodes' parameter timeline_dir) and show its "
                       "typical step: each callback's and publish's start, end, wall and CPU "
                       "time after the step's /clock publish (medians over the steps), and "
                       "each node's share; for a realtime run also where each missed sample "
                       "lost its time. Prints the tables; writes timeline.md and "
                       "timeline.png.")
    p.add_argument("run", help="a run folder holding timeline/, or the timeline folder")
    p.add_argument("--out", default="", help="where to write (default: RUN)")
    p.add_argument("--skip-steps", type=int_between(0, 1_000_000), default=20, metavar="N",
                   help="steps left out at the start (start-up, first solves)")
    p.set_defaults(func=_cmd_timeline)

    try:
        from traction_control.bags.cli import add_parsers as add_bag_parsers
    except ImportError:  # rosbags/mcap or rclpy not installed
        pass
    else:
        add_bag_parsers(sub)
    try:
        from traction_control.cloud.cli import add_parsers
    except ImportError:  # the cloud extra (zenoh) is not installed
        pass
    else:
        add_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``traction``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except TractionError as exc:
        print(f"traction {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. --out where nothing can be written: no traceback
        print(f"traction {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"traction {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
