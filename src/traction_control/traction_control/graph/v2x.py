"""``traction demo --v2x``: the friction map served by a real cloud service through the bridge.

For every configuration run (so that runs do not learn from one another):

1. a fresh cloud service process on loopback (:class:`~traction_control.cloud.fleet.CloudProcess`:
   ``traction cloud serve --insecure-loopback``, Ed25519-signed maps, an empty SQLite store);
2. seeded with the scenario's friction: the controller map on [0, ``SEED_LENGTH_M``) cut at
   its segment edges and into pieces of at most 50 m (the observation span limit), each
   submitted as an acknowledged observation (both wheel tracks when they agree,
   confidence 1). The service then serves what the file map says (0.25 m cells; the
   step-mu step at 1.0 m is on a cell edge), at confidence 1 - e^-1 = 0.63;
3. the graph runs with the ``v2x_bridge`` (insecure loopback, trusting only this service's
   key) and the map server V2X-only (``scenario_map: false``, ``v2x_enabled: true``): the
   preview comes from the cloud or not at all. The plant starts once the map server holds
   the verified map and hears the link;
4. during the run the bridge uploads the cells it has left behind, after the run (its
   ``~/upload``) all the rest of what the wheels felt (acknowledged).

The report compares each configuration with the same run in process with the file map.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from traction_control.analysis.metrics import compute_metrics
from traction_control.analysis.trace import Trace
from traction_control.cloud.fleet import CloudProcess
from traction_control.control.command import MODES
from traction_control.errors import TractionError
from traction_control.friction.arbiter import DEFAULT_SETTINGS, FrictionArbiter
from traction_control.friction.map import FrictionMap
from traction_control.graph.session import GraphSession, GraphSpec
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

SEED_LENGTH_M = 200.0
SEED_PIECE_M = 50.0  # the cloud's longest observation span [m]
VEHICLE_ID = "demo-veh"
COMPARED = ("peak_slip_fr_low_mu", "mean_accel_low_mu_mps2", "rmse_slip_fr", "distance_m")


def seed_observations(fmap: FrictionMap, length_m: float = SEED_LENGTH_M
                      ) -> list[tuple[float, float, str, float]]:
    """(start_m, end_m, side, mu) observations that describe ``fmap`` on [0, length_m) [m].

    Stretches where the map knows nothing (NaN) are left out; a stretch whose sides differ
    gives one observation per side.
    """
    edges = {0.0, length_m} | {e for s in fmap.segments for e in (s.start_m, s.end_m)
                               if 0.0 < e < length_m}
    out: list[tuple[float, float, str, float]] = []
    for a, b in itertools.pairwise(sorted(edges)):
        mu_left, mu_right = (float(v) for v in fmap.sample(0.5 * (a + b))[:, 0])
        sides = ([("both", mu_left)] if mu_left == mu_right
                 else [("left", mu_left), ("right", mu_right)])
        pieces = max(1, math.ceil((b - a) / SEED_PIECE_M - 1e-9))
        bounds = np.linspace(a, b, pieces + 1)
        for lo, hi in itertools.pairwise(bounds):
            out += [(float(lo), float(hi), side, mu) for side, mu in sides if math.isfinite(mu)]
    return out


class DemoCloud:
    """A cloud service process seeded with a map, and the parameters that point the graph at it.

    Args:
        work_dir: where the service keeps its store, keys and log.
        road: the road identifier (the scenario's name).
    """

    def __init__(self, work_dir: Path, road: str) -> None:
        self.road = road
        # a fresh store also in a reused DIR; and no old log, where CloudProcess would find
        # the previous service's "ready"
        for stale in [*work_dir.glob("friction.sqlite*"), work_dir / "service.log"]:
            stale.unlink(missing_ok=True)
        self.process = CloudProcess(work_dir, road)
        self.seeded = 0
        self.initial_map: FrictionMap | None = None  # served right after seeding

    def seed(self, fmap: FrictionMap, length_m: float = SEED_LENGTH_M) -> int:
        """Submit ``fmap`` as acknowledged observations; returns how many were accepted.

        Raises:
            TractionError: the service refused one (naming the reason).
        """
        with self.process.client("demo-seeder") as client:
            for start, end, side, mu in seed_observations(fmap, length_m):
                ack = client.submit(self.road, start, end, side, mu=mu, confidence=1.0)
                if not ack.get("accepted"):
                    raise TractionError(f"cloud refused the seed [{start}, {end}) {side} "
                                        f"mu={mu}: {ack}")
                self.seeded += 1
        return self.seeded

    def served_map(self, length_m: float = SEED_LENGTH_M) -> FrictionMap:
        """The verified map the service serves now on [0, length_m)."""
        with self.process.client("demo-reader") as client:
            return client.fetch_map(self.road, 0.0, length_m)

    def overrides(self) -> dict[str, dict[str, Any]]:
        """Node parameters of a run whose map comes from this service only."""
        return {"v2x_bridge": {"insecure_loopback": True, "connect": self.process.endpoint,
                               "trusted_keys": str(self.process.public),
                               "vehicle_id": VEHICLE_ID, "road_id": self.road},
                "friction_map_server": {"v2x_enabled": True, "scenario_map": False}}

    def close(self) -> None:
        """Stop the service."""
        self.process.stop()


@contextlib.contextmanager
def demo_cloud(spec: GraphSpec, work_dir: Path) -> Iterator[tuple[GraphSpec, DemoCloud]]:
    """A seeded service for ``spec``'s scenario and the spec with the V2X parameters.

    The seed is the scenario's controller map: what the file-map runs are given.
    """
    scenario = load_scenario(spec.scenario)
    cloud = DemoCloud(work_dir, scenario.name)
    try:
        cloud.seed(scenario.controller_map)
        cloud.initial_map = cloud.served_map()
        overrides = {node: dict(values) for node, values in spec.overrides.items()}
        for node, values in cloud.overrides().items():
            overrides.setdefault(node, {}).update(values)
        yield dataclasses.replace(spec, v2x=True, overrides=overrides), cloud
    finally:
        cloud.close()


def trace_summary(trace: Trace) -> dict[str, Any]:
    """Steps per controller mode, and where the torque was first reduced [m] (rows without
    a command, realtime deadline misses, are left out)."""
    modes = np.asarray(trace["mode"], dtype=float)
    known = modes[np.isfinite(modes)].astype(int)
    counts = {f"steps_{MODES[i]}": int(np.sum(known == i)) for i in np.unique(known)}
    reduced = np.nonzero(np.asarray(trace["torque_mod_nm"])
                         < np.asarray(trace["torque_driver_nm"]) - 1.0)[0]
    first = float(np.asarray(trace["position_m"])[reduced[0]]) if reduced.size else math.nan
    return {**counts, "first_reduction_m": first}


def after_run(session: GraphSession, cloud: DemoCloud) -> dict[str, Any]:
    """After a V2X run: upload; the map at the start and after the upload (for the metrics).

    The bridge uploads cells left behind during the run too (every ``upload_period_s``), so
    the map at the start is the one served right after seeding.
    """
    before = cloud.initial_map or FrictionMap([])
    values = session.upload_observations()
    after = cloud.served_map()
    mid = 0.5 * (session.result().trace["position_m"][-1] + 1.0)
    assert session.monitor is not None
    server = session.monitor.status.get("friction_map_server", {})
    return {"v2x_seeded": cloud.seeded, "v2x_map_segments": len(before.segments),
            "v2x_map": before.to_dicts(),
            "v2x_steps_refused": int(server.get("steps_refused", "0")),
            "v2x_contradictions": int(server.get("contradictions", "0")),
            "v2x_maps_rejected": int(values.get("maps_rejected", "0")),
            "v2x_map_updates": int(values.get("updates", "0")),
            "v2x_uploaded": int(values.get("uploads_sent", "0")),
            "v2x_accepted": int(values.get("uploads_accepted", "0")),
            "v2x_map_segments_after": len(after.segments),
            "v2x_mu_fr_at_mid_after": float(after.sample(mid)[1, 0]),
            **trace_summary(session.result().trace)}


def references(results: dict[str, dict[str, Any]], scenario: str,
               preset: str | None) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """The same configurations in process: with the scenario's file map, and with the
    arbiter fed the map the cloud served (as ``traction fleet`` drives; the link always up).

    Returns:
        (file-map runs, arbiter runs): metrics and modes per configuration.
    """
    setup = Setup.load(preset=preset)
    files, arbiters = {}, {}
    for configuration, metrics in results.items():
        result = run(setup, load_scenario(scenario), configuration)
        files[configuration] = {**compute_metrics(result.trace, result.solver_failures),
                                **trace_summary(result.trace)}
        if "v2x_map" not in metrics:
            continue
        arbiter = FrictionArbiter(DEFAULT_SETTINGS, file_map=None, v2x_expected=True)
        arbiter.set_v2x_map(FrictionMap.from_dicts(metrics["v2x_map"]), now_s=0.0)
        result = run(setup, load_scenario(scenario), configuration, arbiter=arbiter,
                     on_step=lambda out, a=arbiter: a.heard_from_link(out.state.time_s))
        arbiters[configuration] = {**compute_metrics(result.trace, result.solver_failures),
                                   **trace_summary(result.trace)}
    return files, arbiters


def _f(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return all(math.isclose(a[k], b[k], rel_tol=5e-6, abs_tol=1e-12) for k in COMPARED)


def report_section(results: dict[str, dict[str, Any]], reference: dict[str, dict[str, Any]],
                   arbiter: dict[str, dict[str, Any]]) -> Iterator[str]:
    """The report's section on the cloud map (one row per configuration)."""
    yield "## Friction map from the cloud (`--v2x`)"
    yield ""
    yield ("Each run had its own cloud service process on loopback, seeded with the scenario's "
           "friction (acknowledged observations, signed maps); the map server had no file map "
           "and took the map only from the `v2x_bridge`, which verified every map and update "
           "against the service's key. *File map* is the same configuration in process with "
           "the scenario's map.")
    yield ""
    yield ("| configuration | cloud map segments | controller steps preview / map-fallback | "
           "steps the map was refused (contradictions) | torque first reduced at [m] (file "
           "map) | peak slip FR on low mu (file map) | mean accel on low mu [m/s^2] (file map) "
           "| maps refused | observations uploaded / accepted |")
    yield "|---|---|---|---|---|---|---|---|---|"
    for name, m in results.items():
        ref = reference.get(name, {})
        yield (f"| {name} | {m.get('v2x_map_segments', '-')} | "
               f"{m.get('steps_preview', 0)} / {m.get('steps_map-fallback', 0)} | "
               f"{m.get('v2x_steps_refused', '-')} ({m.get('v2x_contradictions', '-')}) | "
               f"{_f(m.get('first_reduction_m'), 2)} ({_f(ref.get('first_reduction_m'), 2)}) | "
               f"{_f(m.get('peak_slip_fr_low_mu'))} ({_f(ref.get('peak_slip_fr_low_mu'))}) | "
               f"{_f(m.get('mean_accel_low_mu_mps2'), 2)} "
               f"({_f(ref.get('mean_accel_low_mu_mps2'), 2)}) | "
               f"{m.get('v2x_maps_rejected', '-')} | {m.get('v2x_uploaded', '-')} / "
               f"{m.get('v2x_accepted', '-')} |")
    yield ""
    same = [n for n, m in results.items() if n in reference and _same(m, reference[n])]
    core = [n for n, m in results.items() if n in arbiter and _same(m, arbiter[n])]
    if same:
        yield (f"With the map from the cloud, {', '.join(same)} gave the file-map run's numbers "
               "to 6 significant digits (" + ", ".join(COMPARED) + ").")
    if core:
        yield (f"{', '.join(core)} gave the numbers of the in-process loop with the core "
               "`FrictionArbiter` fed the same cloud map (what `traction fleet` runs): the map "
               "server runs that very logic.")
    for name, m in results.items():
        if m.get("v2x_contradictions") and name in arbiter:
            yield (f"{name}: the on-board estimate contradicted the map "
                   f"{m['v2x_contradictions']} times, so for {m['v2x_steps_refused']} steps mu "
                   "now came from the wheels instead of the map (mean acceleration on low mu "
                   f"{_f(m.get('mean_accel_low_mu_mps2'), 2)} m/s^2, file map "
                   f"{_f(reference.get(name, {}).get('mean_accel_low_mu_mps2'), 2)}).")
    after = {n: m["v2x_mu_fr_at_mid_after"] for n, m in results.items()
             if "v2x_mu_fr_at_mid_after" in m}
    if after:
        yield ("After each run's upload, the service's mu (FR) halfway along the driven patch: "
               + ", ".join(f"{n} {_f(v)}" for n, v in after.items()) + " (seeded 0.3).")
    yield ""
