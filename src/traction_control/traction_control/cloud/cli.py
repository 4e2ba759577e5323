"""Command line of the friction cloud: ``traction cloud serve | router | certs | stats``.

Hook into the ``traction`` command with :func:`add_parsers`; every sub-command sets
``func`` so that ``args.func(args)`` runs it and returns the exit status (0 ok,
1 runtime failure such as an unreachable router, 2 bad arguments or configuration).
Until ``traction`` exists: ``python -m traction_control.cloud.cli serve --help``.

Security is on by default (``config/zenoh/router.json5``: TLS, user/password, ACL);
``--insecure-loopback`` drops all three and is refused for any endpoint that is not
on the loopback interface.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Sequence

import zenoh

from traction_control.argtypes import positive_float, positive_int
from traction_control.cloud import keys
from traction_control.cloud.errors import CloudConfigError, CloudError
from traction_control.cloud.fusion import FusionParams
from traction_control.cloud.make_certs import make_certs
from traction_control.cloud.service import FrictionService, ServiceSettings
from traction_control.cloud.signing import Signer, load_private_key
from traction_control.cloud.store import FrictionStore
from traction_control.cloud.zenoh_config import (insecure_config, is_loopback_endpoint,
                                                 load_config, open_session)
from traction_control.errors import ConfigError
from traction_control.paths import config_dir

LOG = logging.getLogger("traction_control.cloud")


def _zenoh_dir() -> Path:
    try:
        return config_dir() / "zenoh"
    except ConfigError:  # no vehicle.yaml found: fall back to the source checkout
        return Path(__file__).resolve().parents[4] / "config" / "zenoh"


ZENOH_DIR = _zenoh_dir()
"""``config/zenoh`` beside the stack's configuration (:func:`traction_control.paths.config_dir`)."""


def _identifier(text: str) -> str:
    if not keys.ID_PATTERN.match(text):
        raise argparse.ArgumentTypeError(f"{text!r} does not match {keys.ID_PATTERN.pattern}")
    return text


def _id_list(text: str) -> tuple[str, ...]:
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    for item in items:
        _identifier(item)
    return items


def _add_connection(p: argparse.ArgumentParser, default_config: str) -> None:
    p.add_argument("--zenoh-config", type=Path, default=ZENOH_DIR / default_config,
                   help=f"Zenoh JSON5 config (default: config/zenoh/{default_config})")
    p.add_argument("--certs-dir", type=Path, default=None,
                   help="where `traction cloud certs` wrote the keys (default: certs/ beside "
                        "the config)")
    p.add_argument("--credentials", type=Path, default=None,
                   help="user/password JSON of this identity (default for serve: "
                        "<certs-dir>/credentials/<service-id>.json when it exists)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="listen endpoint, e.g. tls/0.0.0.0:7447 (repeatable; replaces the "
                        "config's)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="router to connect to, e.g. tls/cloud-a.example:7447 (repeatable)")
    p.add_argument("--insecure-loopback", action="store_true",
                   help="plain TCP, no authentication, no ACL: tests on 127.0.0.1 only")
    p.add_argument("--log-level", default="INFO",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"])


def _add_commands(sub: Any) -> None:
    serve = sub.add_parser("serve", help="run the friction service (a Zenoh router with an "
                           "embedded SQLite store)",
                           description="Run the cloud friction service: fuse observations, "
                           "serve signed maps and updates over Zenoh.")
    _add_connection(serve, "router.json5")
    serve.add_argument("--upstream-only", action="store_true",
                       help="behind a mesh: connect out (--connect, TLS, own credentials) to "
                            "routers that enforce the ACL; accept no vehicles (listen on "
                            "loopback only) and so run without an ACL here")
    serve.add_argument("--db", type=Path, default=Path("out/cloud/friction.sqlite"),
                       help="SQLite store (default: out/cloud/friction.sqlite)")
    serve.add_argument("--signing-key", type=Path, default=None,
                       help="Ed25519 private key PEM (default: <certs-dir>/map_signing.key)")
    serve.add_argument("--service-id", type=_identifier, default="svc-1")
    serve.add_argument("--roads", type=_id_list, default=(),
                       help="comma-separated roads of this shard (default: every road)")
    defaults = FusionParams()
    serve.add_argument("--cell-m", type=positive_float, default=defaults.cell_m,
                       help=f"cell length [m] (default {defaults.cell_m}; fixed per store)")
    serve.add_argument("--half-life-s", type=positive_float, default=defaults.half_life_s,
                       help=f"evidence half-life [s] (default {defaults.half_life_s})")
    serve.add_argument("--w-max", type=positive_float, default=defaults.w_max,
                       help=f"evidence weight cap [-] (default {defaults.w_max})")
    settings = ServiceSettings()
    serve.add_argument("--max-observation-age-s", type=positive_float,
                       default=settings.max_observation_age_s)
    serve.add_argument("--max-clock-skew-s", type=positive_float, default=settings.max_clock_skew_s)
    serve.add_argument("--prune-period-s", type=positive_float, default=settings.prune_period_s)
    serve.set_defaults(func=run_serve)

    router = sub.add_parser("router", help="run a plain Zenoh router of the mesh",
                            description="Run a Zenoh router (no service) with the same "
                            "TLS, authentication and ACL as the services.")
    _add_connection(router, "router.json5")
    router.set_defaults(func=run_router)

    certs = sub.add_parser("certs", help="make the CA, router certificate, map signing key "
                           "and credentials", description="Write TLS certificates, the map "
                           "signing key and user credentials (run once).")
    certs.add_argument("--out", type=Path, default=ZENOH_DIR / "certs")
    certs.add_argument("--hosts", type=_split, default=("localhost", "127.0.0.1"),
                       help="comma-separated names/addresses of the routers")
    certs.add_argument("--services", type=_id_list, default=("svc-1",),
                       help="comma-separated service/operator user names")
    certs.add_argument("--vehicles", type=_id_list, default=("veh-1",),
                       help="comma-separated vehicle user names (= vehicle ids)")
    certs.add_argument("--days", type=positive_int, default=825)
    certs.add_argument("--force", action="store_true", help="replace an existing set")
    certs.set_defaults(func=run_certs)

    stats = sub.add_parser("stats", help="print the counters of a service (JSON)")
    _add_connection(stats, "vehicle.json5")
    stats.add_argument("service_id", type=_identifier)
    stats.add_argument("--timeout-s", type=positive_float, default=3.0)
    stats.set_defaults(func=run_stats)


def _split(text: str) -> tuple[str, ...]:
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    if not items:
        raise argparse.ArgumentTypeError("give at least one value")
    return items


def add_parsers(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``cloud`` and its sub-commands to the ``traction`` command's subparsers."""
    cloud: argparse.ArgumentParser = subparsers.add_parser(
        "cloud", help="cloud friction service (Zenoh)",
        description="Cloud friction service and its tools.")
    _add_commands(cloud.add_subparsers(dest="cloud_command", required=True, metavar="COMMAND"))
    return cloud


def _certs_dir(args: argparse.Namespace) -> Path:
    return Path(args.certs_dir if args.certs_dir is not None
                else args.zenoh_config.parent / "certs")


def _zenoh(args: argparse.Namespace, *, mode: str, default_credentials: str | None) -> zenoh.Config:
    if args.insecure_loopback:
        if not args.listen and not args.connect:
            raise CloudConfigError("--insecure-loopback needs --listen or --connect endpoints "
                                   "on 127.0.0.1")
        return insecure_config(mode=mode, listen=args.listen, connect=args.connect)
    certs = _certs_dir(args)
    credentials = args.credentials
    if credentials is None and default_credentials is not None:
        candidate = certs / "credentials" / f"{default_credentials}.json"
        credentials = candidate if candidate.is_file() else None
    upstream_only = getattr(args, "upstream_only", False)
    listen = args.listen or None
    if upstream_only:
        if not args.connect:
            raise CloudConfigError("--upstream-only needs --connect to the mesh's routers")
        listen = args.listen or ["tls/127.0.0.1:0"]
        outside = [e for e in listen if not is_loopback_endpoint(e)]
        if outside:
            raise CloudConfigError(f"--upstream-only listens on loopback only, not {outside}")
    config = load_config(args.zenoh_config, certs_dir=args.certs_dir, listen=listen,
                         connect=args.connect or None, credentials=credentials)
    if upstream_only:
        # Zenoh's usrpwd login is one-way: on links this router opened, the remote router
        # has no user name, so a default-deny ACL here would drop all mesh traffic.
        config.insert_json5("access_control/enabled", "false")
    return config


def _wait_for_signal() -> None:
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    while not stop.wait(0.5):
        pass


def run_serve(args: argparse.Namespace) -> int:
    """``traction cloud serve``: run until SIGTERM/SIGINT."""
    params = FusionParams(cell_m=args.cell_m, half_life_s=args.half_life_s, w_max=args.w_max)
    settings = ServiceSettings(service_id=args.service_id, roads=tuple(args.roads),
                               max_observation_age_s=args.max_observation_age_s,
                               max_clock_skew_s=args.max_clock_skew_s,
                               prune_period_s=args.prune_period_s)
    key_path = args.signing_key if args.signing_key is not None \
        else _certs_dir(args) / "map_signing.key"
    signer = Signer(load_private_key(key_path))
    config = _zenoh(args, mode="router", default_credentials=args.service_id)
    store = FrictionStore(args.db, params)
    session = open_session(config, f"service {args.service_id}")
    service = FrictionService(session, store, signer, settings)
    try:
        service.start()
        LOG.info("ready: store %s, %d accepted observations, update_seq %d", args.db,
                 store.accepted_count(), store.update_seq())
        _wait_for_signal()
    finally:
        service.stop()
        session.close()
        store.close()
    return 0


def run_router(args: argparse.Namespace) -> int:
    """``traction cloud router``: a plain router until SIGTERM/SIGINT."""
    session = open_session(_zenoh(args, mode="router", default_credentials=None), "router")
    try:
        LOG.info("ready: router %s", session.info.zid())
        _wait_for_signal()
    finally:
        session.close()
    return 0


def run_certs(args: argparse.Namespace) -> int:
    """``traction cloud certs``: write the deployment's keys and credentials."""
    paths = make_certs(args.out, hosts=args.hosts, services=args.services,
                       vehicles=args.vehicles, days=args.days, force=args.force)
    for name in sorted(paths):
        print(paths[name])
    return 0


def run_stats(args: argparse.Namespace) -> int:
    """``traction cloud stats SERVICE_ID``: print the service's counters."""
    session = open_session(_zenoh(args, mode="client", default_credentials=None), "stats")
    try:
        for reply in session.get(keys.stats_key(args.service_id), timeout=args.timeout_s):
            if reply.ok is not None:
                print(json.dumps(json.loads(reply.ok.payload.to_bytes()), indent=2))
                return 0
    finally:
        session.close()
    print(f"traction cloud stats: no answer from {args.service_id} within {args.timeout_s} s",
          file=sys.stderr)
    return 1


def dispatch(args: argparse.Namespace) -> int:
    """Run ``args.func`` with logging set up; errors become a message and a status."""
    logging.basicConfig(level=getattr(args, "log_level", "INFO"), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except CloudConfigError as exc:
        print(f"traction cloud: error: {exc}", file=sys.stderr)
        return 2
    except CloudError as exc:
        print(f"traction cloud: error: {exc}", file=sys.stderr)
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m traction_control.cloud.cli COMMAND ...``."""
    parser = argparse.ArgumentParser(prog="python -m traction_control.cloud.cli",
                                     description="Cloud friction service and its tools.")
    _add_commands(parser.add_subparsers(dest="cloud_command", required=True, metavar="COMMAND"))
    return dispatch(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
