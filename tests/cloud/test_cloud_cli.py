"""``python -m traction_control.cloud.cli``: help, bad arguments, certificate files."""

from __future__ import annotations

import argparse
import json
import stat
import subprocess
from pathlib import Path

import pytest

from cloud_helpers import CLI
from traction_control.cloud import cli


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=60, check=False)


def test_help_of_every_command() -> None:
    for command in ("serve", "router", "certs", "stats"):
        out = run(command, "--help")
        assert out.returncode == 0 and "usage:" in out.stdout, out.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["serve", "--cell-m", "-1"], "must be a finite number > 0"),
    (["serve", "--roads", "A1,b/c"], "does not match"),
    (["serve", "--insecure-loopback", "--listen", "tcp/192.0.2.1:7447"], "loopback only"),
    (["serve", "--insecure-loopback"], "needs --listen or --connect"),
    (["serve", "--zenoh-config", "/nonexistent.json5"], "nonexistent"),
    (["certs", "--vehicles", "veh 1"], "does not match"),
    (["bogus"], "invalid choice"),
])
def test_bad_arguments_exit_non_zero_with_the_reason(args: list[str], message: str,
                                                     signing_files: tuple[Path, Path]) -> None:
    if args[0] == "serve":
        args = [*args, "--signing-key", str(signing_files[0])]
    out = run(*args)
    assert out.returncode == 2 and message in out.stderr, out.stderr


def test_certs_writes_private_files_0600_and_refuses_to_overwrite(tmp_path: Path) -> None:
    out_dir = tmp_path / "certs"
    assert cli.main(["certs", "--out", str(out_dir), "--services", "svc-a",
                     "--vehicles", "veh-1,veh-2"]) == 0
    for name in ("ca.key", "router.key", "map_signing.key", "users.txt",
                 "credentials/veh-1.json"):
        assert stat.S_IMODE((out_dir / name).stat().st_mode) == 0o600, name
    roles = json.loads((out_dir / "roles.json").read_text())
    assert roles == {"services": ["svc-a"], "vehicles": ["veh-1", "veh-2"]}
    users = [line.split(":")[0] for line in (out_dir / "users.txt").read_text().splitlines()]
    assert users == ["svc-a", "veh-1", "veh-2"]
    again = run("certs", "--out", str(out_dir))
    assert again.returncode == 2 and "--force" in again.stderr


def test_add_parsers_hooks_into_a_parent_command() -> None:
    parser = argparse.ArgumentParser(prog="traction")
    cli.add_parsers(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["cloud", "serve", "--roads", "A1,B7", "--service-id", "svc-9"])
    assert (args.roads, args.service_id, args.func) == (("A1", "B7"), "svc-9", cli.run_serve)
