"""DDS domains for isolated runs: each run on this machine gets one no other run holds.

A graph run, a bag re-run and the tests each put their nodes on a DDS domain of their own,
so that two runs on one machine never hear each other. Picking the domain at random among
the 101 that Fast DDS's default ports allow on Linux collides for two concurrent runs with
a chance of 1 in 101; when it does, both graphs join: every node hears two plants, two
controllers, and the lockstep plant waits for commands that were stamped by the other
graph. (Seen here: a run whose controller passed the driver's torque through for 19 906
of 12 000 steps, every endpoint matched twice.)

:class:`DomainLease` therefore holds an exclusive ``flock`` on a file per domain in the
temporary directory while its run lasts. The lock belongs to the open file of this process:
the node processes do not inherit it, and it goes when this process ends, however it ends,
so a killed run leaves no domain taken.
"""

from __future__ import annotations

import fcntl
import os
import secrets
import tempfile
from pathlib import Path

from traction_control.graph.processes import GraphError

DOMAIN_IDS = range(1, 102)  # 1..101: Fast DDS's default port mapping fits under 32768 on Linux


def lock_directory() -> Path:
    """Where the domains' lock files live (``$TMPDIR/traction-dds-domains``)."""
    return Path(tempfile.gettempdir()) / "traction-dds-domains"


class DomainLease:
    """A DDS domain held for this process until :meth:`release` (or the end of a ``with``).

    Args:
        domain_id: the domain wanted; None: a free one of :data:`DOMAIN_IDS`, at random.

    Raises:
        GraphError: ``domain_id`` is outside :data:`DOMAIN_IDS` or held by another run, or
            (None) every domain is held.
    """

    _fd: int | None = None  # set while held (also when __init__ raised: __del__ reads it)

    def __init__(self, domain_id: int | None = None) -> None:
        if domain_id is not None and domain_id not in DOMAIN_IDS:
            raise GraphError(f"domain_id {domain_id}: expected {DOMAIN_IDS.start}.."
                             f"{DOMAIN_IDS.stop - 1}")
        lock_directory().mkdir(parents=True, exist_ok=True)
        wanted = [domain_id] if domain_id is not None else \
            secrets.SystemRandom().sample(list(DOMAIN_IDS), len(DOMAIN_IDS))
        for candidate in wanted:
            if self._take(candidate):
                self.domain_id = candidate
                return
        if domain_id is not None:
            raise GraphError(f"DDS domain {domain_id} is held by another run on this machine "
                             f"(lock {self._path(domain_id)})")
        raise GraphError(f"every DDS domain {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is held "
                         f"by another run on this machine (locks in {lock_directory()})")

    @staticmethod
    def _path(domain_id: int) -> Path:
        return lock_directory() / f"{domain_id}.lock"

    def _take(self, domain_id: int) -> bool:
        # read-only: a flock needs no write access, so a file another user made will do
        fd = os.open(self._path(domain_id), os.O_RDONLY | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    @property
    def held(self) -> bool:
        """True until released."""
        return self._fd is not None

    def release(self) -> None:
        """Give the domain back (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)  # closing the last descriptor drops the flock
            self._fd = None

    def __del__(self) -> None:
        self.release()

    def __enter__(self) -> "DomainLease":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
