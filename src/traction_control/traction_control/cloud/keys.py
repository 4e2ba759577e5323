"""Zenoh key expressions of the friction service, and the identifiers inside them.

Key expressions (``<road>`` and ``<vehicle>`` match :data:`ID_PATTERN`):

========================================  =====================  ==========================
key expression                            who writes             what
========================================  =====================  ==========================
``traction/friction/<road>/map``          service (queryable)    the signed map; selector
                                                                 parameters ``start_m`` and
                                                                 ``end_m`` [m] give the range
``traction/friction/<road>/updates``      service (put)          signed cell updates
``traction/friction/<road>/obs/<vehicle>`` vehicle (put / query)  observations; a query with
                                                                 the observation as payload
                                                                 is answered once committed
``traction/service/<service_id>/stats``   service (queryable)    counters (operators only)
========================================  =====================  ==========================
"""

from __future__ import annotations

import re

from traction_control.cloud.errors import PayloadError

PREFIX = "traction/friction"
ID_PATTERN = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
"""Road, vehicle and service identifiers: 1-64 of ``A-Z a-z 0-9 _ -``.

No ``/``, ``*``, ``$``, ``?``, ``#`` or ``@``, so an identifier is always exactly one
key-expression chunk and never a wildcard.
"""


def check_id(value: object, what: str) -> str:
    """Return ``value`` if it is a valid identifier.

    Raises:
        PayloadError: ``bad_type`` when not a string, ``out_of_range`` when the pattern fails.
    """
    if not isinstance(value, str):
        raise PayloadError("bad_type", f"{what} must be a string, got {type(value).__name__}")
    if not ID_PATTERN.match(value):
        raise PayloadError("out_of_range", f"{what}={value[:80]!r} does not match "
                           f"{ID_PATTERN.pattern}")
    return value


def map_key(road: str) -> str:
    """Key of the map queryable of ``road``."""
    return f"{PREFIX}/{road}/map"


def updates_key(road: str) -> str:
    """Key the service puts cell updates of ``road`` on."""
    return f"{PREFIX}/{road}/updates"


def observation_key(road: str, vehicle_id: str) -> str:
    """Key a vehicle puts its observations of ``road`` on."""
    return f"{PREFIX}/{road}/obs/{vehicle_id}"


def stats_key(service_id: str) -> str:
    """Key of the counters queryable of one service."""
    return f"traction/service/{service_id}/stats"


def parse_observation_key(key: str) -> tuple[str, str]:
    """Split ``traction/friction/<road>/obs/<vehicle>`` into (road, vehicle).

    Raises:
        PayloadError: ``key_mismatch`` when the key does not have that shape.
    """
    parts = key.split("/")
    if len(parts) != 5 or "/".join(parts[:2]) != PREFIX or parts[3] != "obs":
        raise PayloadError("key_mismatch",
                           f"key {key[:120]!r} is not {PREFIX}/<road>/obs/<vehicle>")
    return parts[2], parts[4]


def parse_road_key(key: str, leaf: str) -> str:
    """The road of ``traction/friction/<road>/<leaf>``.

    Raises:
        PayloadError: ``key_mismatch`` when the key does not have that shape.
    """
    parts = key.split("/")
    if len(parts) != 4 or "/".join(parts[:2]) != PREFIX or parts[3] != leaf:
        raise PayloadError("key_mismatch", f"key {key[:120]!r} is not {PREFIX}/<road>/{leaf}")
    return parts[2]
