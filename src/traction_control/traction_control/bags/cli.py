"""The bag sub-commands of ``traction``: ``record``, ``replay``, ``report``, ``road``.

Registered by :func:`add_parsers` from :mod:`traction_control.cli`. Bad input (no such bag, a
foreign or cut-off bag that lacks what is asked, an existing output bag) ends the command
with exit status 2 and the reason (a :class:`~traction_control.errors.BagError`).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from traction_control.argtypes import non_negative_float, positive_float, positive_int
from traction_control.bags.parts import PARTS
from traction_control.bags.writer import DEFAULT_CHUNK_BYTES
from traction_control.control.settings import CONFIGURATIONS
from traction_control.errors import BagError
from traction_control.nodes import topics

RECORD_NODE = "traction_record"


def _cmd_record(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from traction_control.nodes.recorder import Recorder
    from traction_control.nodes.runtime import make_executor

    info = dict(_pairs(args.info, "--info"))
    parameters = {"bag_path": str(Path(args.out).resolve()), "topics": ",".join(args.topics),
                  "chunk_bytes": args.chunk_bytes, "chunk_period_s": args.chunk_period,
                  "run_info": json.dumps(info, sort_keys=True),
                  "use_sim_time": args.use_sim_time}
    with tempfile.TemporaryDirectory() as tmp:
        params = Path(tmp) / "recorder.yaml"
        params.write_text(yaml.safe_dump({"/**": {"ros__parameters": parameters}}),
                          encoding="utf-8")
        # its own node name, so that it does not pose as a run's recorder on /diagnostics
        rclpy.init(args=["traction-record", "--ros-args", "-r", f"__node:={RECORD_NODE}",
                         "--params-file", str(params)])
        node = None
        try:
            node = Recorder()
            executor = make_executor()
            executor.add_node(node)
            if not args.quiet:
                print(f"recording {', '.join(node.wanted)} into {args.out} (Ctrl-C to stop)",
                      flush=True)
            deadline = time.monotonic() + args.duration if args.duration else None
            while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    if args.inputs_for:
        return _rerun(args)
    if args.out or args.external or args.configuration or args.scenario or args.set:
        raise BagError("replay: --out, --external, --configuration, --scenario and --set "
                       "belong to --inputs-for PART")
    from traction_control.bags.replay import replay

    def progress(done: int, total: int) -> None:
        if not args.quiet:
            print(f"\rreplayed {done}/{total}", end="", flush=True)

    stats = replay(args.bag, rate=args.rate, topics_=args.topics, start_s=args.start,
                   loop=args.loop, delay_s=args.delay, progress=progress)
    if not args.quiet:
        print(f"\nreplayed {stats.messages} messages ({stats.loops} pass(es), "
              f"{stats.bag_span_s:.3f} s of bag time) in {stats.wall_s:.2f} s, "
              f"{args.delay:g} s of it the wait for subscribers")
    if stats.unacknowledged:
        print("traction replay: warning: the last messages of "
              f"{', '.join(stats.unacknowledged)} were not acknowledged by every subscriber "
              "before the end", file=sys.stderr)
    return 0


def _rerun(args: argparse.Namespace) -> int:
    if not args.out:
        raise BagError("replay --inputs-for: give --out DIR for the comparison report")
    if args.loop or args.topics:
        raise BagError("replay --inputs-for: the part's inputs are chosen by the part; "
                       "--loop and --topics do not apply")
    from traction_control.bags.rerun import rerun_part

    overrides: dict[str, dict[str, Any]] = {}
    for key, value in _pairs(args.set, "--set"):
        node, _, name = key.rpartition(":")
        if not node or not name:
            raise BagError(f"--set {key}={value}: expected NODE:NAME=VALUE")
        overrides.setdefault(node, {})[name] = yaml.safe_load(value)

    def progress(done: int, total: int) -> None:
        if not args.quiet and (done % 50 == 0 or done == total):
            print(f"\rstep {done}/{total}", end="", flush=True)

    result = rerun_part(Path(args.bag), args.inputs_for, Path(args.out),
                        configuration=args.configuration, scenario=args.scenario,
                        overrides=overrides, external=args.external,
                        step_timeout_s=args.step_timeout, progress=progress)
    if not args.quiet:
        print()
        for note in result["notes"]:
            print(f"  {note}")
        for topic, comparison in result["topics"].items():
            field, worst = max(comparison["fields"].items(), key=lambda kv: kv[1]["max_abs"],
                               default=(None, None))
            largest = (f"; largest difference {worst['max_abs']:.6g} in {field}"
                       if field and worst is not None and worst["max_abs"] > 0
                       else "; every field equal")
            print(f"{topic}: {comparison['steps_compared']} steps compared, "
                  f"{comparison['identical_steps']} identical{largest}")
        print(f"wrote {args.out}/compare.md, compare.json, compare.png")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from traction_control.bags.report import REPORT_KEYS, write_bag_report

    metrics = write_bag_report(Path(args.bag), Path(args.out), scenario=args.scenario,
                               configuration=args.configuration)
    if not args.quiet:
        if metrics.get("bag_recovery"):
            print(f"bag cut short: {metrics['bag_recovery']}")
        for key in REPORT_KEYS:
            print(f"{key:28s} {metrics[key]}")
        print(f"wrote {args.out}/metrics.json, trace.csv, fig3.png, estimation.png, report.md")
    return 0


def _cmd_road(args: argparse.Namespace) -> int:
    from traction_control.bags.road import road_from_bag

    survey = road_from_bag(Path(args.bag), Path(args.out), topic=args.topic,
                           spacing_m=args.spacing, max_speed_mps=args.max_speed)
    if not args.quiet:
        print(f"{survey.fixes} fixes, {survey.no_fix} without a fix, {survey.jumps} jumps: "
              f"{len(survey.points_deg)} points, {survey.length_m:.1f} m")
        print(f"wrote {args.out}")
    return 0


def _pairs(items: list[str] | None, option: str) -> list[tuple[str, str]]:
    out = []
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise BagError(f"{option} {item!r}: expected KEY=VALUE")
        out.append((key, value))
    return out


def add_parsers(sub: Any) -> None:
    """Add ``record``, ``replay``, ``report`` and ``road`` to the ``traction`` sub-parsers."""
    p = sub.add_parser("record", help="record the stack's topics into a rosbag2 bag (MCAP)",
                       description="Subscribe to the stack's topics (all of the graph by "
                       "default) on ROS_DOMAIN_ID and write a rosbag2 bag with MCAP storage, "
                       "in small chunks flushed as they fill; Ctrl-C (or --duration) writes "
                       "the summary and metadata.yaml and prints what was received and "
                       "missed per topic.")
    p.add_argument("--out", required=True, help="bag directory to create (must not exist)")
    p.add_argument("--topics", nargs="+", default=[], metavar="TOPIC",
                   help="topics to record (default: every topic of the graph)")
    p.add_argument("--chunk-bytes", type=positive_int, default=DEFAULT_CHUNK_BYTES,
                   help=f"MCAP chunk size [bytes] (default {DEFAULT_CHUNK_BYTES})")
    p.add_argument("--chunk-period", type=positive_float, default=0.5,
                   help="write a chunk at least this often [s] (default 0.5)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="stamp messages with /clock time (as the stack in lockstep)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="stop after this much wall time [s] (default: at Ctrl-C)")
    p.add_argument("--info", nargs="+", metavar="KEY=VALUE",
                   help="run information stored in the bag (e.g. configuration=preview "
                   "scenario=step-mu preset=simulation mode=lockstep)")
    p.add_argument("--quiet", action="store_true", help="no start message")
    p.set_defaults(func=_cmd_record)

    p = sub.add_parser("replay", help="publish a bag with its timing, or re-run a part on it",
                       description="Publish the recorded messages with their timing and "
                       "/clock on ROS_DOMAIN_ID, so nodes with use_sim_time process them as "
                       "if live. --inputs-for PART instead starts the part fresh (lockstep, "
                       "isolated domain, the recorded run's settings), feeds it the recorded "
                       "inputs sample by sample and compares its outputs with the recorded "
                       "ones (compare.md, compare.json, compare.png in --out).")
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("--rate", type=positive_float, default=1.0, help="playback speed (default 1)")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="topics to publish (default: all in the bag)")
    p.add_argument("--start", type=non_negative_float, default=0.0,
                   help="skip this much bag time [s]")
    p.add_argument("--loop", action="store_true", help="start over at the end, until Ctrl-C")
    p.add_argument("--delay", type=non_negative_float, default=1.0,
                   help="wait this long for subscribers before publishing [s] (default 1)")
    p.add_argument("--inputs-for", choices=sorted(PARTS), default=None, metavar="PART",
                   help=f"re-run a part of the graph on the bag's inputs: {sorted(PARTS)}")
    p.add_argument("--out", default=None, help="--inputs-for: comparison report directory")
    p.add_argument("--configuration", choices=CONFIGURATIONS, default=None,
                   help="--inputs-for: another configuration than the recorded one")
    p.add_argument("--scenario", default=None,
                   help="--inputs-for: scenario, if the bag does not name it")
    p.add_argument("--set", nargs="+", metavar="NODE:NAME=VALUE",
                   help="--inputs-for: override node parameters (e.g. "
                   "nmpc_controller:publish_debug=false)")
    p.add_argument("--external", action="store_true",
                   help="--inputs-for: start nothing; feed the part's nodes already running "
                   "on ROS_DOMAIN_ID (lockstep, use_sim_time)")
    p.add_argument("--step-timeout", type=positive_float, default=10.0,
                   help="--inputs-for: wall time to wait for each step's outputs [s]")
    p.add_argument("--quiet", action="store_true", help="no progress or summary")
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("report", help="metrics and plots of a run from its bag alone",
                       description="Compute what `traction sim` writes (metrics.json, "
                       "trace.csv, fig3.png, estimation.png) from a recorded bag alone, plus "
                       "report.md with what the bag held; a bag cut short is read up to its "
                       "last complete chunk, and the report says so.")
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--scenario", default=None, help="label, if the bag does not name it")
    p.add_argument("--configuration", default=None, help="label, if the bag does not name it")
    p.add_argument("--quiet", action="store_true", help="no summary")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("road", help="a road's line (road.yaml points) from a bag's GNSS fixes",
                       description="Draw the road a recorded drive followed as a polyline "
                       "of WGS84 points, from its sensor_msgs/NavSatFix fixes: a fix at least "
                       "--spacing from the last point kept becomes a point (a car at rest "
                       "adds none), fixes without a fix and jumps faster than --max-speed are "
                       "left out, and the last fix closes the line; S = 0 at the first fix. "
                       "Writes a file to use as config/road.yaml or as a scenario's "
                       "geometry:. The line is as good as the receiver: map with RTK.")
    p.add_argument("bag", help="bag directory (or .mcap / .db3 file)")
    p.add_argument("--out", required=True, help="road file to write (must not exist)")
    p.add_argument("--topic", default=topics.GNSS_FIX,
                   help=f"the NavSatFix topic (default {topics.GNSS_FIX})")
    p.add_argument("--spacing", type=positive_float, default=20.0,
                   help="least distance between points [m] (1-1000, default 20)")
    p.add_argument("--max-speed", type=positive_float, default=90.0,
                   help="a fix farther from the last good one than this speed allows is a "
                   "jump [m/s] (1-1000, default 90)")
    p.add_argument("--quiet", action="store_true", help="no summary")
    p.set_defaults(func=_cmd_road)
