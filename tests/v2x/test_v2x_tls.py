"""The bridge's defaults are the secure ones: config/zenoh/vehicle.json5 (TLS, CA, login) with
the vehicle's credentials and the service's public key, against a service with TLS, login
and ACL on loopback. A vehicle without credentials is refused at start-up, naming the file.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from traction_msgs.msg import FrictionPreview
from v2x_helpers import ROAD, free_port, start_v2x_nodes, wait_connected, wait_for

from traction_control.nodes import topics
from traction_control.nodes.runtime import EXIT_CONFIG_ERROR

CLI = [sys.executable, "-m", "traction_control.cloud.cli"]


def test_bridge_connects_with_tls_login_and_acl_by_default(
        group, probe, node_executables: Path, repo: Path, domain_env: dict,
        tmp_path: Path) -> None:
    certs = tmp_path / "certs"
    made = subprocess.run([*CLI, "certs", "--out", str(certs), "--services", "svc-s",
                           "--vehicles", "veh-1,veh-2"], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    endpoint = f"tls/127.0.0.1:{free_port()}"
    log = tmp_path / "service.log"
    with open(log, "wb") as stream:
        service = subprocess.Popen([*CLI, "serve", "--certs-dir", str(certs), "--listen", endpoint,
                                    "--db", str(tmp_path / "friction.sqlite"),
                                    "--service-id", "svc-s"], stderr=stream,
                                   stdout=subprocess.DEVNULL)
    try:
        wait_for(lambda: "ready" in log.read_text(errors="replace"), 30.0, "the secure service")
        # veh-2 reports the step (its own key, as the ACL demands); veh-1's bridge previews it
        from traction_control.cloud.client import ClientSettings, FrictionCloudClient
        from traction_control.cloud.signing import load_public_key
        from traction_control.cloud.zenoh_config import load_config
        settings = ClientSettings(vehicle_id="veh-2",
                                  trusted_keys=(load_public_key(certs / "map_signing.pub"),))
        config = load_config(repo / "config/zenoh/vehicle.json5", certs_dir=certs,
                             connect=[endpoint], credentials=certs / "credentials/veh-2.json")
        with FrictionCloudClient.connect(config, settings) as reporter:
            assert reporter.submit(ROAD, 1.0, 40.0, "both", mu=0.3, confidence=1.0)["accepted"]
        start_v2x_nodes(group, node_executables, repo, domain_env, tmp_path, bridge={
            "certs_dir": str(certs), "connect": endpoint, "vehicle_id": "veh-1"})
        wait_connected(probe)
        maps = wait_for(lambda: probe.messages(topics.V2X_FRICTION_MAP), 20.0, "the map")
        assert maps[-1].verified and maps[-1].source == "cloud svc-s"
        assert [(s.start, s.end, s.mu_right) for s in maps[-1].segments] == [(1.0, 40.0, 0.3)]
        probe.drive(lambda t: (0.5, 2.0))
        wait_for(lambda: any(p.mode == FrictionPreview.MODE_PREVIEW and 0.3 in p.mu_right
                             for p in probe.messages(topics.FRICTION_PREVIEW)), 20.0,
                 "the patch in the preview")
        # /diagnostics comes once a period: the latest status may predate the connection
        wait_for(lambda: probe.value("v2x_bridge", "link") == "up", 10.0,
                 "the bridge to report its link up on /diagnostics")
    finally:
        service.terminate()
        service.wait(timeout=10)


def test_a_bridge_without_credentials_is_refused_at_start_naming_the_file(
        node_executables: Path, repo: Path, domain_env: dict, tmp_path: Path) -> None:
    process = subprocess.run(
        [str(node_executables / "v2x_bridge"), "--ros-args", "--params-file",
         str(repo / "config/traction_control.yaml"), "-p", f"v2x_bridge:certs_dir:={tmp_path}",
         "-p", "v2x_bridge:vehicle_id:=veh-9"], env=domain_env, capture_output=True, text=True,
        timeout=60)
    assert process.returncode == EXIT_CONFIG_ERROR, process.stderr
    assert "v2x_bridge: error:" in process.stderr and str(tmp_path) in process.stderr
