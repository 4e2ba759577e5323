"""Make everything a secure deployment needs, once: ``traction cloud certs --out DIR``.

Writes into ``DIR`` (default ``config/zenoh/certs/``, git-ignored), refusing to
overwrite an existing set unless ``force``:

- ``ca.pem`` / ``ca.key``: a private certificate authority (ECDSA P-256). Keep
  ``ca.key`` offline; it is only needed to issue more router certificates.
- ``router.pem`` / ``router.key``: the TLS certificate of the routers/services, valid
  for ``hosts`` (DNS names and IP addresses, default ``localhost``, ``127.0.0.1``).
- ``map_signing.key`` / ``map_signing.pub``: the Ed25519 key pair the service signs
  maps with; vehicles get the ``.pub`` only.
- ``users.txt``: the Zenoh usrpwd dictionary (``user:password`` lines, mode 0600; Zenoh
  stores passwords in clear, so protect the file).
- ``roles.json``: which users are ``services`` (may write maps and updates) and
  which are ``vehicles`` (may only put their own observations); read by
  :mod:`traction_control.cloud.zenoh_config` to fill the ACL.
- ``credentials/<user>.json``: ``{"user", "password"}`` for each identity, to hand
  to that vehicle or service.

Private files are written with mode 0600.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import secrets
from pathlib import Path
from typing import Sequence

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from traction_control.cloud.errors import CloudConfigError
from traction_control.cloud.keys import ID_PATTERN
from traction_control.cloud.signing import write_key_pair, write_private

ROUTER_CN = "traction-friction-router"
"""Common name of the router certificate (TLS checks host names against the SAN)."""
FILES = ("ca.pem", "ca.key", "router.pem", "router.key", "map_signing.key", "map_signing.pub",
         "users.txt", "roles.json")


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _san(hosts: Sequence[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(names)


def make_certs(out_dir: str | Path, *, hosts: Sequence[str] = ("localhost", "127.0.0.1"),
               services: Sequence[str] = ("svc-1",), vehicles: Sequence[str] = ("veh-1",),
               days: int = 825, force: bool = False) -> dict[str, Path]:
    """Create the CA, router certificate, map signing key and credentials.

    Args:
        out_dir: directory to write into (created).
        hosts: names and addresses the routers are reached at.
        services: user names of services and operators.
        vehicles: user names of vehicles (use the vehicle id).
        days: validity of the router certificate [d] (the CA gets ten times that).
        force: overwrite an existing set.

    Returns:
        The written paths by file name.

    Raises:
        CloudConfigError: bad names, clashing users, or files exist without ``force``.
    """
    out = Path(out_dir)
    users = [*services, *vehicles]
    bad = [u for u in users if not ID_PATTERN.match(u)]
    if bad:
        raise CloudConfigError(f"certs: user names {bad} do not match {ID_PATTERN.pattern}")
    if len(set(users)) != len(users):
        raise CloudConfigError(f"certs: user names must be unique, got {users}")
    if not hosts:
        raise CloudConfigError("certs: give at least one host name or address")
    if not 1 <= days <= 3650:
        raise CloudConfigError(f"certs: days={days} outside [1, 3650]")
    existing = [f for f in FILES if (out / f).exists()]
    if existing and not force:
        raise CloudConfigError(f"certs: {out} already holds {existing}; pass --force to replace")
    out.mkdir(parents=True, exist_ok=True)
    (out / "credentials").mkdir(exist_ok=True)

    now = datetime.datetime.now(datetime.timezone.utc)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "traction-control friction CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5))
          .not_valid_after(now + datetime.timedelta(days=10 * days))
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, key_cert_sign=True, crl_sign=True,
                                       encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    router_key = ec.generate_private_key(ec.SECP256R1())
    router = (x509.CertificateBuilder()
              .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, ROUTER_CN)]))
              .issuer_name(ca_name).public_key(router_key.public_key())
              .serial_number(x509.random_serial_number())
              .not_valid_before(now - datetime.timedelta(minutes=5))
              .not_valid_after(now + datetime.timedelta(days=days))
              .add_extension(_san(hosts), critical=False)
              .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
              .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                    ExtendedKeyUsageOID.CLIENT_AUTH]),
                             critical=False)
              .sign(ca_key, hashes.SHA256()))
    paths = {name: out / name for name in FILES}
    paths["ca.pem"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    write_private(paths["ca.key"], _key_pem(ca_key))
    paths["router.pem"].write_bytes(router.public_bytes(serialization.Encoding.PEM))
    write_private(paths["router.key"], _key_pem(router_key))
    write_key_pair(paths["map_signing.key"], paths["map_signing.pub"])

    lines = []
    for user in users:
        password = secrets.token_urlsafe(24)
        lines.append(f"{user}:{password}")
        cred = out / "credentials" / f"{user}.json"
        write_private(cred, json.dumps({"user": user, "password": password}).encode())
        paths[f"credentials/{user}.json"] = cred
    write_private(paths["users.txt"], ("\n".join(lines) + "\n").encode())
    paths["roles.json"].write_text(json.dumps({"services": list(services),
                                               "vehicles": list(vehicles)}, indent=2) + "\n")
    return paths
