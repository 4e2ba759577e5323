"""Message types of the stack for bags: ROS 2 Jazzy's, plus traction_msgs from its .msg files.

A bag must carry, for every recorded type, its message definition (the type and every nested
type, in ROS 2's concatenated ``.msg`` format) and its type hash (RIHS01), so that other tools
decode it without the stack. Both come from a rosbags typestore: rosbags' own Jazzy store for
the standard packages (std_msgs, builtin_interfaces, sensor_msgs, diagnostic_msgs,
rosgraph_msgs, ...) and ``traction_msgs`` registered from its ``.msg`` files. The hashes equal
those rosidl generated for the installed packages (a test checks).

The ``.msg`` files are looked up in the installed share directories first
(``<prefix>/share/<package>/msg``, the prefixes of ``AMENT_PREFIX_PATH`` and this
interpreter's), then in the repository's ``msgs/``; any other package found there is
registered on demand, so a user's own types can be recorded too.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

from traction_control.errors import BagError

_REPO_MSGS = Path(__file__).resolve().parents[4] / "msgs"
HEADER_TYPE = "std_msgs/msg/Header"


def share_dirs(package: str) -> list[Path]:
    """Directories that may hold ``<package>``'s ``.msg`` files, most authoritative first."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    dirs = [prefix / "share" / package / "msg" for prefix in prefixes]
    dirs.append(_REPO_MSGS / package / "msg")
    return [d for d in dict.fromkeys(dirs) if d.is_dir()]


def _register_package(store: Typestore, package: str) -> bool:
    """Register every ``.msg`` of ``package`` found on disk; False when none is found."""
    for directory in share_dirs(package):
        types = {}
        for path in sorted(directory.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"),
                                            f"{package}/msg/{path.stem}"))
        if types:
            store.register(types)
            return True
    return False


@functools.lru_cache(maxsize=1)
def stack_typestore() -> Typestore:
    """The typestore of the stack's bags: Jazzy's types and traction_msgs.

    Raises:
        BagError: traction_msgs' .msg files are nowhere to be found.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    if not _register_package(store, "traction_msgs"):
        raise BagError("traction_msgs: no .msg files found (looked in the installed share "
                       f"directories and {_REPO_MSGS / 'traction_msgs' / 'msg'})")
    return store


def ensure_type(store: Typestore, msgtype: str) -> None:
    """Make ``msgtype`` (``pkg/msg/Name``) known to ``store``, loading its package if needed.

    Raises:
        BagError: neither the store nor any share directory knows the type.
    """
    if msgtype in store.fielddefs:
        return
    package = msgtype.split("/", 1)[0]
    if not _register_package(store, package) or msgtype not in store.fielddefs:
        raise BagError(f"message type {msgtype}: no definition known (not a Jazzy type, and "
                       f"no {package}/msg/*.msg in {[str(d) for d in share_dirs(package)]})")


@functools.lru_cache(maxsize=None)
def definition(msgtype: str) -> tuple[str, str]:
    """The message definition and RIHS01 type hash of ``msgtype`` for a bag (computed once
    per type: the writer asks per topic, the reader per read of a topic).

    Returns:
        (definition in ROS 2's concatenated .msg format with every nested type, type hash).

    Raises:
        BagError: the type is unknown.
    """
    store = stack_typestore()
    ensure_type(store, msgtype)
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


def has_sequence(msgtype: str) -> bool:
    """True when ``msgtype`` starts with ``std_msgs/Header header`` then ``uint64 sequence``
    (the stack's convention; such messages count their samples)."""
    store = stack_typestore()
    try:
        ensure_type(store, msgtype)
    except BagError:
        return False
    fields = store.fielddefs[msgtype][1]
    if len(fields) < 2:
        return False
    (name0, desc0), (name1, desc1) = fields[0], fields[1]
    base1 = desc1[1][0] if isinstance(desc1[1], tuple) else desc1[1]  # ("uint64", 0)
    return name0 == "header" and desc0[1] == HEADER_TYPE and name1 == "sequence" \
        and base1 == "uint64"
