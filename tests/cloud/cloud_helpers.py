"""Helpers for the cloud tests: real Zenoh sessions on loopback, no multicast scouting.

In-process fixtures (router + service in the test process) serve the fast tests;
:class:`ServiceProcess` runs ``python -m traction_control.cloud.cli`` as a real
subprocess where kill/restart or separate routers matter.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from traction_control.cloud.client import ClientSettings, FrictionCloudClient
from traction_control.cloud.errors import CloudConnectionError, CloudRequestError
from traction_control.cloud.fusion import FusionParams
from traction_control.cloud.service import FrictionService, ServiceSettings
from traction_control.cloud.signing import Signer
from traction_control.cloud.store import FrictionStore
from traction_control.cloud.zenoh_config import insecure_config, open_session


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def client_for(endpoint: str, vehicle_id: str, key: Ed25519PrivateKey | None = None, *,
               trusted: Sequence[Ed25519PublicKey] = (),
               timeout_s: float = 2.0) -> FrictionCloudClient:
    """A loopback client (plain TCP) trusting ``key``'s public key (or ``trusted``)."""
    keys_ = tuple(trusted) or ((key.public_key(),) if key is not None else ())
    settings = ClientSettings(vehicle_id=vehicle_id, trusted_keys=keys_,
                              query_timeout_s=timeout_s)
    return FrictionCloudClient.connect(insecure_config(mode="client", connect=[endpoint]),
                                       settings)


class InProcessService:
    """A router session with a :class:`FrictionService` inside the test process."""

    def __init__(self, store_path: str, settings: ServiceSettings) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.key = Ed25519PrivateKey.generate()
        self.store = FrictionStore(store_path, FusionParams())
        self.session = open_session(insecure_config(mode="router", listen=[self.endpoint]),
                                    "test router")
        self.service = FrictionService(self.session, self.store, Signer(self.key), settings)
        self.service.start()

    def client(self, vehicle_id: str = "veh-1") -> FrictionCloudClient:
        return client_for(self.endpoint, vehicle_id, self.key)

    def close(self) -> None:
        self.service.stop()
        self.session.close()
        self.store.close()


CLI = [sys.executable, "-m", "traction_control.cloud.cli"]


class ServiceProcess:
    """``python -m traction_control.cloud.cli <command> ...`` as a subprocess.

    Args:
        args: the command and its arguments (``serve --db ...``).
        log: file receiving the process's stderr.
    """

    def __init__(self, args: Sequence[str], log: Path) -> None:
        self.args = list(args)
        self.log = log
        self._log_file = open(log, "ab")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([*CLI, *self.args], stdout=subprocess.DEVNULL,
                                     stderr=self._log_file, env={**os.environ,
                                                                 "PYTHONUNBUFFERED": "1"})

    def wait_log(self, text: str, timeout_s: float = 15.0) -> None:
        """Wait until ``text`` appears in the log (fails if the process exits)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log.read_text(errors="replace"):
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.args[0]} exited {self.proc.returncode}:\n"
                                     + self.log.read_text(errors="replace"))
            time.sleep(0.05)
        raise AssertionError(f"{text!r} not in log after {timeout_s} s:\n"
                             + self.log.read_text(errors="replace"))

    def kill(self) -> None:
        """SIGKILL, no clean-up in the service."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self) -> int:
        """SIGTERM and wait; returns the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log_file.close()
        return int(self.proc.returncode)


def connect_retry(make: Callable[[], FrictionCloudClient],
                  timeout_s: float = 10.0) -> FrictionCloudClient:
    """Call ``make()`` until it returns a connected client (the router may still start)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return make()
        except CloudConnectionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def wait_stats(client: FrictionCloudClient, service_id: str,
               timeout_s: float = 10.0) -> dict[str, Any]:
    """Poll the stats queryable until the service answers."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return client.stats(service_id)
        except CloudRequestError:  # until the service is up
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def wait_for(predicate: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Poll ``predicate()`` until true."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.02)


