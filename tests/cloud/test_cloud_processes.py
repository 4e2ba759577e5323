"""The service as a real subprocess: SIGKILL and restart, and two services sharded by road."""

from __future__ import annotations

from pathlib import Path

import pytest

from cloud_helpers import ServiceProcess, client_for, connect_retry, free_port, wait_stats
from traction_control.cloud.errors import CloudRequestError
from traction_control.cloud.signing import load_public_key, write_key_pair


def test_killed_service_restarts_with_the_same_map_and_no_lost_observation(
        tmp_path: Path, signing_files: tuple[Path, Path],
        processes: list[ServiceProcess]) -> None:
    private, public = signing_files
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = ["serve", "--insecure-loopback", "--listen", endpoint, "--db",
            str(tmp_path / "friction.sqlite"), "--signing-key", str(private),
            "--service-id", "svc-r"]
    first = ServiceProcess(args, tmp_path / "first.log")
    processes.append(first)
    first.wait_log("ready")
    trusted = (load_public_key(public),)
    vehicle = connect_retry(lambda: client_for(endpoint, "veh-1", trusted=trusted))
    acks = [vehicle.submit("A1", 10.0 + i, 11.5 + i, "both" if i % 2 else "left",
                           mu=round(0.2 + 0.05 * i, 2), confidence=0.9) for i in range(12)]
    assert [a["accepted"] for a in acks] == [True] * 12
    replayable = vehicle.observation("A1", 40.0, 41.0, "right", mu=0.7, confidence=0.5)
    assert vehicle.send_raw("A1", replayable.to_json())["accepted"]
    before = vehicle.fetch_body("A1", 0.0, 60.0)
    first.kill()  # right after the last acknowledgement: nothing may be lost
    vehicle.close()

    second = ServiceProcess(args, tmp_path / "second.log")
    processes.append(second)
    second.wait_log("ready: store")
    vehicle = connect_retry(lambda: client_for(endpoint, "veh-1", trusted=trusted))
    stats = wait_stats(vehicle, "svc-r")
    after = vehicle.fetch_body("A1", 0.0, 60.0)
    assert (stats["accepted_total"], stats["accepted_since_start"]) == (13, 0)
    assert (before.seq, after.seq) == (13, 13)
    assert len(after.left) == len(before.left) > 5 and len(after.right) == len(before.right)
    for old, new in zip(before.left + before.right, after.left + after.right, strict=True):
        assert (new.start_m, new.end_m, new.mu, new.n_obs, new.last_obs_s, new.valid_until_s) \
            == (old.start_m, old.end_m, old.mu, old.n_obs, old.last_obs_s, old.valid_until_s)
        assert new.confidence == pytest.approx(old.confidence, abs=2e-3)  # decays with time
    ack = vehicle.send_raw("A1", replayable.to_json())  # the replay guard survived too
    assert (ack["accepted"], ack["reason"]) == (False, "replayed")
    assert "ready: store" in second.log.read_text() and "13 accepted" in second.log.read_text()
    vehicle.close()
    assert second.stop() == 0  # SIGTERM: clean exit


def test_two_services_sharded_by_road_serve_one_vehicle(tmp_path: Path,
                                                        processes: list[ServiceProcess]) -> None:
    hub = f"tcp/127.0.0.1:{free_port()}"
    processes.append(ServiceProcess(["router", "--insecure-loopback", "--listen", hub],
                                    tmp_path / "hub.log"))
    trusted = []
    for name, road in (("svc-a", "A1"), ("svc-b", "B7")):
        key = tmp_path / f"{name}.key"
        trusted.append(write_key_pair(key, tmp_path / f"{name}.pub"))
        processes.append(ServiceProcess(
            ["serve", "--insecure-loopback", "--listen", f"tcp/127.0.0.1:{free_port()}",
             "--connect", hub, "--db", str(tmp_path / f"{name}.sqlite"), "--signing-key",
             str(key), "--service-id", name, "--roads", road], tmp_path / f"{name}.log"))
    for proc in processes:
        proc.wait_log("ready")
    vehicle = connect_retry(lambda: client_for(hub, "veh-1", trusted=trusted))
    for name in ("svc-a", "svc-b"):
        wait_stats(vehicle, name)
    assert vehicle.submit("A1", 5.0, 6.0, "both", mu=0.25, confidence=1.0)["accepted"]
    assert vehicle.submit("B7", 5.0, 6.0, "both", mu=0.85, confidence=1.0)["accepted"]
    a1, b7 = vehicle.fetch_body("A1", 0.0, 10.0), vehicle.fetch_body("B7", 0.0, 10.0)
    assert (a1.service_id, a1.left[0].mu) == ("svc-a", 0.25)
    assert (b7.service_id, b7.left[0].mu) == ("svc-b", 0.85)
    assert vehicle.fetch_map("A1", 0.0, 10.0).sample(5.5)[:, 0].tolist() == [0.25, 0.25]
    assert vehicle.fetch_map("B7", 0.0, 10.0).sample(5.5)[:, 0].tolist() == [0.85, 0.85]
    stats = {n: vehicle.stats(n) for n in ("svc-a", "svc-b")}
    assert [stats[n]["accepted_total"] for n in ("svc-a", "svc-b")] == [1, 1]
    assert [stats[n]["roads"] for n in ("svc-a", "svc-b")] == [["A1"], ["B7"]]
    with pytest.raises(CloudRequestError, match="no reply"):
        vehicle.fetch_map("C9", 0.0, 10.0)  # no shard owns C9
    vehicle.close()
