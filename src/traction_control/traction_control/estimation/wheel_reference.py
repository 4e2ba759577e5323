"""When the free rear wheels may serve the speed estimator as a measurement of V.

Braking, they may not: they slip backwards, and a locked wheel reads about zero while the
car slides on. The estimator decides on each wheel sample ``wheel_window_s`` after it was
taken (a fixed lag: the estimate of now is the lagged filter's, carried forward on the
accelerometer), from these tests:

* **consistent**: from the sample to now the wheels' speed changed as the accelerometer
  (less the learnt bias) says the car's did, within ``wheel_consistency_mps``: a wheel that
  locks, slips more and more, or spins back up does not. So the samples at the start of a
  slip are judged with the slip that follows them;
* **close**: the wheels are no slower than the lagged estimate by more than
  ``wheel_gate_mps``, or than ``wheel_gate_sigmas`` standard deviations of the innovation
  once the estimate has grown that uncertain (in the direction of travel: an undriven
  wheel cannot spin up on its own, so one faster than the estimate passes);
* **steady**: the wheels' own acceleration over the window after the sample is that of
  the window before it, within ``wheel_consistency_mps`` over a window, the two rear wheels
  agree within ``wheel_spread_mps``, and they turn at ``wheel_rolling_mps`` or more. This
  one needs no accelerometer, so a wrong bias (a grade coming up, an offset) cannot fail it.

:class:`WheelReference` keeps the trust. The wheels are trusted until a sample is not both
consistent and close; then they stay distrusted until a sample is both again, or until
they have been steady for ``wheel_settle_s``: then the filter takes them back as new
(the estimate, or the bias it was carried on, is what went wrong meanwhile), and for
``wheel_settle_s`` more they need only be close, while the bias is learnt again. A locked wheel,
or one locked of the two, is never steady; a wheel braked at a constant slip is, so under
long steady braking the estimate reads the rear tyres' slip (there is no brake signal to
tell). The first sample is taken as new when it is not close: a wrong initial speed.
"""

from __future__ import annotations

from typing import Any


class WheelReference:
    """The trust in the rear wheels of one estimator (settings: ``EstimatorSettings``)."""

    def __init__(self, settings: Any) -> None:
        self.settings = settings
        self.trusted = True
        self._started = False
        self._steady_since: float | None = None
        self._relearn_until = -1.0  # after a take-back as new: closeness alone suffices [s]

    def decide(self, time_s: float, consistent: bool, close: bool,
               steady: bool) -> tuple[bool, bool]:
        """One wheel sample at ``time_s`` [s] and its tests: returns (fuse it, fuse it as
        new: forget what the filter was sure of)."""
        if not self._started:
            self._started = True
            if consistent:
                return True, not close
        if self.trusted:
            self.trusted = close and (consistent or time_s < self._relearn_until)
            return self.trusted, False
        if consistent and close:
            self.trusted, self._steady_since = True, None
            return True, False
        if not steady:
            self._steady_since = None
            return False, False
        if self._steady_since is None:
            self._steady_since = time_s
        if time_s - self._steady_since >= self.settings.wheel_settle_s:
            self.trusted, self._steady_since = True, None
            self._relearn_until = time_s + self.settings.wheel_settle_s
            return True, True
        return False, False
