"""Exceptions of the cloud friction service and its vehicle-side client."""

from __future__ import annotations

from traction_control.errors import ConfigError, TractionError


class CloudError(TractionError):
    """Base class of every error raised on purpose by :mod:`traction_control.cloud`."""


class CloudConfigError(ConfigError, CloudError):
    """A cloud configuration file, key or command-line value is missing or wrong."""


class PayloadError(CloudError):
    """A payload was refused; ``reason`` is one of :data:`schema.REFUSAL_REASONS`.

    Args:
        reason: short machine-readable reason (``malformed``, ``out_of_range``, ...).
        detail: what was wrong and what was expected, for the log.
    """

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class SignatureError(CloudError):
    """A signed envelope is unsigned, signed by an unknown key, or its signature is wrong."""


class MapRejectedError(CloudError):
    """A map or update from the cloud failed verification or validation; it is never used."""


class CloudRequestError(CloudError):
    """The cloud refused a request or did not answer in time."""


class CloudConnectionError(CloudError):
    """No Zenoh session could be opened (no router reachable, TLS or credentials refused)."""


class StoreError(CloudError):
    """The friction store (SQLite) is unusable: wrong schema version, cell size or path."""
