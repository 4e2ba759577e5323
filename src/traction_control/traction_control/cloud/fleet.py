"""``traction fleet``: connected vehicles teach one cloud service where the road is slippery.

One real cloud service process (``traction cloud serve`` on loopback, signed maps, a
fresh SQLite store) and K vehicles that drive the same road one after another, each the
in-process closed loop with the preview controller fed by a
:class:`~traction_control.friction.arbiter.FrictionArbiter`:

1. the vehicle fetches the signed map of the road from the service (the first one gets
   an empty map: it drives on what its own wheels tell it, in current-mu mode where it
   knows nothing ahead);
2. it drives, estimating the friction at each front wheel
   (:mod:`traction_control.estimation.friction_estimator`);
3. it uploads what its wheels felt
   (:class:`~traction_control.estimation.observations.ObservationBuilder`: confident
   estimates per 0.25 m cell and side, carried back to where a spin began) as acknowledged
   observations; the service fuses them into the map the next vehicle gets.

The report plots the peak front-right slip per vehicle.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tqdm import tqdm  # noqa: E402

from traction_control.analysis.metrics import json_ready  # noqa: E402
from traction_control.cloud.client import ClientSettings, FrictionCloudClient  # noqa: E402
from traction_control.cloud.errors import CloudConnectionError  # noqa: E402
from traction_control.cloud.signing import write_key_pair  # noqa: E402
from traction_control.cloud.zenoh_config import insecure_config  # noqa: E402
from traction_control.errors import TractionError  # noqa: E402
from traction_control.estimation.observations import ObservationBuilder  # noqa: E402
from traction_control.friction.arbiter import DEFAULT_SETTINGS, FrictionArbiter  # noqa: E402
from traction_control.sim.experiment import Setup, run, write_run  # noqa: E402
from traction_control.sim.scenario import load_scenario  # noqa: E402
from traction_control.sim.stack import StackOutput  # noqa: E402

ROAD_LENGTH_M = 200.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class CloudProcess:
    """The cloud service as a subprocess on loopback (plain TCP: tests and demos only)."""

    def __init__(self, work_dir: Path, road: str) -> None:
        work_dir.mkdir(parents=True, exist_ok=True)
        self.key, self.public = work_dir / "map_signing.key", work_dir / "map_signing.pub"
        self.public_key = write_key_pair(self.key, self.public)
        self.endpoint = f"tcp/127.0.0.1:{_free_port()}"
        self.log_path = work_dir / "service.log"
        self._log = open(self.log_path, "ab")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "traction_control.cloud.cli", "serve", "--insecure-loopback",
             "--listen", self.endpoint, "--db", str(work_dir / "friction.sqlite"),
             "--signing-key", str(self.key), "--service-id", "fleet-cloud", "--roads", road],
            stdout=subprocess.DEVNULL, stderr=self._log, start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self._wait_ready()

    def _wait_ready(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if "ready" in self.log_path.read_text(errors="replace"):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.stop()
        raise TractionError("the cloud service did not start:\n"
                            + self.log_path.read_text(errors="replace")[-2000:])

    def client(self, vehicle_id: str, timeout_s: float = 10.0) -> FrictionCloudClient:
        """A connected client for ``vehicle_id`` that trusts this service's key."""
        settings = ClientSettings(vehicle_id=vehicle_id, trusted_keys=(self.public_key,))
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                return FrictionCloudClient.connect(
                    insecure_config(mode="client", connect=[self.endpoint]), settings)
            except CloudConnectionError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def stop(self) -> None:
        """SIGTERM the service (SIGKILL if it does not end)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        self._log.close()


def run_fleet(out_dir: Path, *, vehicles: int = 4, scenario_name: str = "step-mu",
              configuration: str = "preview", show_progress: bool = True,
              setup: Setup | None = None) -> list[dict[str, Any]]:
    """Drive ``vehicles`` vehicles through one cloud service; write results and fleet.json.
    ``setup``: vehicle and controller (default: the repository's configuration)."""
    if vehicles < 1:
        raise TractionError(f"fleet: vehicles={vehicles}: expected at least 1")
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(scenario_name)
    road = scenario.name
    setup = setup or Setup.load()
    cloud = CloudProcess(out_dir / "cloud", road)
    rows: list[dict[str, Any]] = []
    try:
        for i in tqdm(range(1, vehicles + 1), desc="fleet", unit="vehicle",
                      disable=not show_progress):
            rows.append(_drive(cloud, setup, scenario, configuration, f"veh-{i}",
                               out_dir / f"veh-{i}"))
    finally:
        cloud.stop()
    with open(out_dir / "fleet.json", "w", encoding="utf-8") as stream:
        json.dump([json_ready(r) for r in rows], stream, indent=2)
    _plot(rows, out_dir / "fleet_peak_slip.png")
    return rows


def _drive(cloud: CloudProcess, setup: Setup, scenario: Any, configuration: str,
           vehicle_id: str, out_dir: Path) -> dict[str, Any]:
    with cloud.client(vehicle_id) as client:
        fmap = client.fetch_map(scenario.name, 0.0, ROAD_LENGTH_M)
        arbiter = FrictionArbiter(DEFAULT_SETTINGS, file_map=None, v2x_expected=True)
        arbiter.set_v2x_map(fmap, now_s=0.0)
        builder = ObservationBuilder()

        def on_step(out: StackOutput) -> None:
            arbiter.heard_from_link(out.state.time_s)  # the session is open all along
            if out.estimates is not None:
                builder.add(out.estimates, (out.state.slip_ratio_fl, out.state.slip_ratio_fr),
                            tuple(out.preview.sigma_ref_now), tuple(out.preview.mu_now),
                            out.state.speed_mps, time.time())

        result = run(setup, scenario, configuration, arbiter=arbiter, on_step=on_step)
        observations = builder.observations()
        accepted = sum(bool(client.submit(scenario.name, o.start_m, o.end_m, o.side, mu=o.mu,
                                          confidence=o.confidence,
                                          stamp_s=o.stamp_s).get("accepted"))
                       for o in observations)
    metrics = write_run(result, out_dir, extra={"vehicle": vehicle_id,
                                                "map_segments": len(fmap.segments),
                                                "uploaded": len(observations),
                                                "accepted": accepted})
    return {"vehicle": vehicle_id, **{k: metrics[k] for k in (
        "peak_slip_fr", "peak_slip_fr_low_mu", "rmse_slip_fr", "mean_accel_low_mu_mps2",
        "distance_m", "solver_failures")}, "map_segments": len(fmap.segments),
        "uploaded": len(observations), "accepted": accepted}


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    xs = range(1, len(rows) + 1)
    ax.plot(xs, [r["peak_slip_fr_low_mu"] for r in rows], "o-", color="tab:red",
            label="peak $\\sigma_{x,FR}$ on low friction")
    ax.set_xticks(list(xs))
    ax.set_xlabel("vehicle (in driving order)")
    ax.set_ylabel("peak slip ratio FR [-]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("Fleet learning: each vehicle uploads what its wheels felt")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
