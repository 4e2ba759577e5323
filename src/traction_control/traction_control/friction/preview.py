"""The friction preview of eq. (19)-(21): mu and sigma_ref at the horizon's points.

    S_fut(k)   = S(k) 1 + V(k) (t_fut - t_fut,0 1)                    (20)
    dx_delay   = V(k) dt_delay                                          (21)
    mu_fut(k)  = f_mu[S_fut(k) + dx_delay 1]  per side                  (19)

In non-preview mode every entry is mu under the wheels now, and dt_delay = 0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.friction.map import FrictionMap


@dataclasses.dataclass(frozen=True)
class FrictionPreview:
    """What the controller needs of the road over its horizon.

    Attributes:
        distances_m: sampled travelled distances S_fut + dx_delay, shape (N+1,) [m].
        mu: friction per side at those distances, shape (2, N+1), rows left/right [-].
        sigma_ref: reference slip ratio (18) at those points, shape (2, N+1) [-].
        mu_now: friction under the wheels now, shape (2,) [-].
        sigma_ref_now: reference slip ratio under the wheels now, shape (2,) [-].
        dt_delay: the delay the preview was shifted by [s].
        dx_delay: V dt_delay [m].
        preview: True when mu ahead was used, False for current-mu mode.
    """

    distances_m: np.ndarray
    mu: np.ndarray
    sigma_ref: np.ndarray
    mu_now: np.ndarray
    sigma_ref_now: np.ndarray
    dt_delay: float
    dx_delay: float
    preview: bool


class PreviewSampler:
    """Samples a :class:`FrictionMap` along the horizon.

    Args:
        reference: eq. (18).
        horizon_steps: N.
        step_s: T_s [s].
        fallback_mu: used where the map does not know mu (NaN) and mu now is unknown too.
    """

    def __init__(self, reference: ReferenceSlipMap, horizon_steps: int, step_s: float,
                 fallback_mu: float = 1.0) -> None:
        self.reference = reference
        self.t_fut = step_s * np.arange(horizon_steps + 1)
        self.fallback_mu = fallback_mu

    def sample(self, fmap: FrictionMap, position_m: float, speed_mps: float,
               fz_n: np.ndarray, *, preview: bool, dt_delay: float = 0.0,
               mu_now: np.ndarray | None = None) -> FrictionPreview:
        """Build the preview at position S(k) [m] and speed V(k) [m/s].

        Args:
            fz_n: vertical loads of the left and right front wheels [N].
            preview: True for eq. (19)-(20); False for mu now along the whole horizon.
            dt_delay: delay to compensate with eq. (21) [s]; ignored without preview.
            mu_now: friction under the wheels now, if known better than from the map
                (e.g. the on-board estimate); default: the map at S.
        """
        speed = max(float(speed_mps), 0.0)
        mu = None
        if preview:
            dx_delay = speed * dt_delay  # (21)
            distances = position_m + speed * self.t_fut + dx_delay  # (20) + shift of (19)
            if mu_now is None:  # mu under the wheels now, in the same lookup
                both = fmap.sample(np.concatenate(((float(position_m),), distances)))
                mu_now, mu = both[:, 0], both[:, 1:]
            else:
                mu = fmap.sample(distances)  # (19)
        else:
            dt_delay, dx_delay = 0.0, 0.0
            distances = np.full(self.t_fut.shape, float(position_m))
            if mu_now is None:
                mu_now = fmap.sample(position_m)[:, 0]
        mu_now = np.where(np.isnan(mu_now), self.fallback_mu, mu_now)
        mu = (np.repeat(mu_now[:, None], self.t_fut.size, axis=1) if mu is None
              else np.where(np.isnan(mu), mu_now[:, None], mu))
        fz = np.asarray(fz_n, dtype=float).reshape(2, 1)
        # eq. (18) along the horizon and now in one call: now is the last column
        sigma = self.reference(np.concatenate((mu, mu_now[:, None]), axis=1), fz)
        sigma_ref, sigma_ref_now = sigma[:, :-1], sigma[:, -1]
        return FrictionPreview(distances_m=distances, mu=mu, sigma_ref=sigma_ref, mu_now=mu_now,
                               sigma_ref_now=sigma_ref_now, dt_delay=float(dt_delay),
                               dx_delay=float(dx_delay), preview=preview)


def is_finite_preview(p: FrictionPreview) -> bool:
    """True when every number in the preview is finite."""
    return bool(np.isfinite(p.mu).all() and np.isfinite(p.sigma_ref).all()
                and math.isfinite(p.dt_delay) and math.isfinite(p.dx_delay))
