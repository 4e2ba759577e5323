"""Building Zenoh session configurations from the JSON5 files in ``config/zenoh/``.

- Relative file paths in the TLS section and ``transport/auth/usrpwd/dictionary_file``
  are resolved against ``certs_dir`` (by file name) when one is given, else against
  the directory of the JSON5 file.
- ``listen`` / ``connect`` endpoints given on the command line replace the file's.
- Credentials (``{"user": ..., "password": ...}`` JSON files written by
  ``traction cloud certs``) are inserted into ``transport/auth/usrpwd`` at run time,
  so no password lives in the repository.
- In ``access_control``, a subject ``usernames`` entry ``"$SERVICES"`` or
  ``"$VEHICLES"`` is replaced by the users of that role in ``roles.json`` (beside the
  dictionary file, written by ``traction cloud certs``); a rule whose key expressions
  contain the chunk ``@user`` is copied once per user of the subjects it applies to, with
  ``@user`` replaced by the user name. That binds vehicle ``veh-7`` to
  ``traction/friction/*/obs/veh-7``: a vehicle cannot put observations in another's
  name. Zenoh reads ACLs once, so a new vehicle needs a restart of the routers.
- :func:`insecure_config` builds a TCP config without TLS, authentication or ACL, and
  refuses any endpoint that is not on the loopback interface.
"""

from __future__ import annotations

import ipaddress
import json
from pathlib import Path
from typing import Any, Sequence

import zenoh

from traction_control.cloud.errors import CloudConfigError, CloudConnectionError

PATH_KEYS = (
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/connect_certificate",
    "transport/auth/usrpwd/dictionary_file",
)
ROLES = ("services", "vehicles")
NOBODY = "-nobody-"
USER_CHUNK = "@user"
"""Key-expression chunk replaced by the user name (a verbatim chunk, valid in Zenoh)."""
"""Stands in for an empty role: an ACL subject must name at least one user."""


def _get(config: zenoh.Config, key: str) -> Any:
    return json.loads(config.get_json(key))


def _insert(config: zenoh.Config, key: str, value: Any, where: str) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise CloudConfigError(f"{where}: cannot set {key}: {exc}") from None


def read_credentials(path: str | Path) -> tuple[str, str]:
    """(user, password) from a credentials JSON file.

    Raises:
        CloudConfigError: missing file, not JSON, or missing/empty fields.
    """
    try:
        obj = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CloudConfigError(f"credentials {path}: {exc}") from None
    if not isinstance(obj, dict) or not all(isinstance(obj.get(k), str) and obj.get(k)
                                            for k in ("user", "password")):
        raise CloudConfigError(f"credentials {path}: expected {{\"user\": str, \"password\": str}}")
    return obj["user"], obj["password"]


def dictionary_users(path: str | Path) -> list[str]:
    """User names of a Zenoh usrpwd dictionary file (``user:password`` lines)."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise CloudConfigError(f"usrpwd dictionary {path}: {exc}") from None
    return [line.split(":", 1)[0] for line in lines if ":" in line and line.strip()]


def is_loopback_endpoint(endpoint: str) -> bool:
    """True when ``proto/host:port`` names a loopback address (127.0.0.0/8, ::1, localhost)."""
    try:
        _, address = endpoint.split("#", 1)[0].split("/", 1)
        host = address.rsplit(":", 1)[0].strip("[]")
    except ValueError:
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def load_config(path: str | Path, *, certs_dir: str | Path | None = None,
                listen: Sequence[str] | None = None, connect: Sequence[str] | None = None,
                credentials: str | Path | None = None) -> zenoh.Config:
    """Load a JSON5 Zenoh config and apply the run-time parts (see the module docstring).

    Raises:
        CloudConfigError: unreadable or invalid file, missing certificate files.
    """
    path = Path(path)
    where = str(path)
    try:
        config = zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        raise CloudConfigError(f"zenoh config {where}: {exc}") from None
    base = Path(certs_dir) if certs_dir is not None else path.parent
    for key in PATH_KEYS:
        value = _get(config, key)
        if value is None:
            continue
        file = Path(value)
        if not file.is_absolute():
            file = base / (file.name if certs_dir is not None else file)
        if not file.is_file():
            raise CloudConfigError(f"zenoh config {where}: {key} -> {file} does not exist "
                                   "(run `traction cloud certs` first)")
        _insert(config, key, str(file.resolve()), where)
    if listen:
        _insert(config, "listen/endpoints", list(listen), where)
    if connect:
        _insert(config, "connect/endpoints", list(connect), where)
    if credentials is not None:
        user, password = read_credentials(credentials)
        _insert(config, "transport/auth/usrpwd/user", user, where)
        _insert(config, "transport/auth/usrpwd/password", password, where)
    _expand_acl_users(config, where)
    return config


def read_roles(dictionary_file: str | Path) -> dict[str, list[str]]:
    """``roles.json`` beside the usrpwd dictionary: ``{"services": [...], "vehicles": [...]}``.

    Raises:
        CloudConfigError: missing or malformed, or naming users not in the dictionary.
    """
    path = Path(dictionary_file).parent / "roles.json"
    try:
        roles = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CloudConfigError(f"roles {path}: {exc} (written by `traction cloud certs`)") from None
    if not isinstance(roles, dict) or not all(
            isinstance(roles.get(k), list) and all(isinstance(u, str) for u in roles[k])
            for k in ROLES):
        raise CloudConfigError(f"roles {path}: expected lists of user names under {ROLES}")
    known = set(dictionary_users(dictionary_file))
    unknown = sorted({u for k in ROLES for u in roles[k]} - known)
    if unknown:
        raise CloudConfigError(f"roles {path}: users {unknown} are not in {dictionary_file}")
    return {k: list(roles[k]) for k in ROLES}


def _expand_acl_users(config: zenoh.Config, where: str) -> None:
    """Fill ``$SERVICES`` / ``$VEHICLES`` and make one rule per user for ``@user`` keys."""
    acl = _get(config, "access_control")
    if not acl or not acl.get("enabled") or not acl.get("subjects"):
        return
    text = json.dumps(acl)
    if not any(f"${role.upper()}" in text for role in ROLES) and USER_CHUNK not in text:
        return
    dictionary = _get(config, "transport/auth/usrpwd/dictionary_file")
    if dictionary is None:
        raise CloudConfigError(f"zenoh config {where}: access_control names roles but "
                               "transport/auth/usrpwd/dictionary_file is not set")
    roles = read_roles(dictionary)
    subjects = {s["id"]: s for s in acl["subjects"]}
    for subject in acl["subjects"]:
        names: list[str] = []
        for name in subject.get("usernames") or []:
            role = name[1:].lower() if name.startswith("$") else ""
            names.extend(roles.get(role, [name]))
        subject["usernames"] = names or [NOBODY]
    rules = {r["id"]: r for r in acl.get("rules") or []}
    per_user = {rid for rid, r in rules.items()
                if any(USER_CHUNK in k for k in r.get("key_exprs") or [])}
    new_rules, new_subjects, new_policies = [], [], []
    for policy in acl.get("policies") or []:
        own = [rid for rid in policy.get("rules") or [] if rid in per_user]
        if not own:
            new_policies.append(policy)
            continue
        rest = [rid for rid in policy["rules"] if rid not in per_user]
        if rest:
            new_policies.append({**policy, "rules": rest})
        for sid in policy.get("subjects") or []:
            for user in subjects[sid]["usernames"]:
                if user == NOBODY:
                    continue
                uid = f"{sid}/{user}"
                new_subjects.append({"id": uid, "usernames": [user]})
                ids = []
                for rid in own:
                    rule = rules[rid]
                    ids.append(f"{rid}/{user}")
                    new_rules.append({**rule, "id": ids[-1], "key_exprs": [
                        k.replace(USER_CHUNK, user) for k in rule["key_exprs"]]})
                new_policies.append({"rules": ids, "subjects": [uid]})
    acl["rules"] = [r for rid, r in rules.items() if rid not in per_user] + new_rules
    acl["subjects"] = list(subjects.values()) + new_subjects
    acl["policies"] = new_policies
    _insert(config, "access_control", acl, where)


def insecure_config(*, mode: str, listen: Sequence[str] = (),
                    connect: Sequence[str] = ()) -> zenoh.Config:
    """A TCP config without TLS, authentication or ACL, for loopback tests only.

    Args:
        mode: ``router``, ``peer`` or ``client``.
        listen, connect: endpoints; every one must be on the loopback interface.

    Raises:
        CloudConfigError: an endpoint is not on loopback, or none is given.
    """
    if not listen and not connect:
        raise CloudConfigError("insecure zenoh config: give at least one listen or connect "
                               "endpoint on loopback")
    for endpoint in [*listen, *connect]:
        if not is_loopback_endpoint(endpoint):
            raise CloudConfigError(f"insecure mode is for loopback only: endpoint {endpoint!r} "
                                   "is not 127.0.0.0/8, ::1 or localhost")
    body: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": mode != "client"}},
    }
    try:
        return zenoh.Config.from_json5(json.dumps(body))
    except zenoh.ZError as exc:
        raise CloudConfigError(f"insecure zenoh config: {exc}") from None


def open_session(config: zenoh.Config, what: str) -> zenoh.Session:
    """Open a Zenoh session, turning failures into :class:`CloudConnectionError`."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise CloudConnectionError(f"{what}: cannot open a zenoh session: {exc}") from None
