"""When the free rear wheels may serve the speed estimator as a measurement of V.

Braking, they may not: they slip backwards, and a locked wheel reads about zero while the
car slides on. The estimator decides on each wheel sample ``wheel_window_s`` after it was
taken (a fixed lag: the estimate of now is the lagged filter's, carried forward on the
accelerometer), from two tests:

* **consistent**: from the sample to now the wheels' speed changed as the accelerometer
  says the car's did, within ``wheel_consistency_mps`` (a rolling wheel follows the body; a
  wheel that locks, slips more and more, or spins back up does not). So the samples at
  the start of a slip are judged with the slip that follows them;
* **close**: the wheels are no slower than the lagged estimate by more than
  ``wheel_gate_mps``, or than ``wheel_gate_sigmas`` standard deviations of the innovation
  once the estimate has grown that uncertain (in the direction of travel: an undriven
  wheel cannot spin up on its own, so one faster than the estimate passes).

:class:`WheelReference` keeps the trust: the wheels are trusted until a sample fails either
test; then they stay distrusted until a sample passes both, or until they have been
consistent for ``wheel_settle_s`` while turning at ``wheel_rolling_mps`` or more, whatever
the estimate says. Then it is the estimate that drifted on the accelerometer meanwhile,
and the filter takes the wheels back as new. A locked wheel turns at a few cm/s and is
never taken back that way; a wheel braked steadily, at a constant slip, would be.
"""

from __future__ import annotations

from typing import Any


class WheelReference:
    """The trust in the rear wheels of one estimator (settings: ``EstimatorSettings``)."""

    def __init__(self, settings: Any) -> None:
        self.settings = settings
        self.trusted = True
        self._consistent_since: float | None = None

    def decide(self, time_s: float, consistent: bool, close: bool,
               wheel_mps: float) -> tuple[bool, bool]:
        """One wheel sample (time ``time_s`` [s], speed ``wheel_mps`` [m/s]) and its tests:
        returns (fuse it, fuse it as new: the estimate drifted)."""
        if self.trusted:
            self.trusted = consistent and close
            return self.trusted, False
        if not consistent:
            self._consistent_since = None
            return False, False
        if self._consistent_since is None:
            self._consistent_since = time_s
        s = self.settings
        settled = (time_s - self._consistent_since >= s.wheel_settle_s
                   and abs(wheel_mps) >= s.wheel_rolling_mps)
        if close or settled:
            self.trusted, self._consistent_since = True, None
            return True, not close
        return False, False
