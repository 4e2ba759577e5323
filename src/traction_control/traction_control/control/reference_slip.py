"""Reference slip ratio sigma_ref = f(mu, F_z) of eq. (18).

sigma_ref is a fixed fraction of the slip ratio at which the tyre's force peaks for
the given friction and vertical load, taken from the tyre's full Magic Formula (the
tyre data the controller is calibrated with). The peak practical slip scales exactly
with mu (B = K / (C D) with D proportional to mu, eq. 11-12), so one table over load
at mu = 1 serves every mu:

    kappa_peak(mu, F_z) = mu kappa_peak(1, F_z),
    sigma_ref = fraction * kappa_peak / (1 + kappa_peak).

A fraction below one keeps the operating point on the rising side of the curve,
where the force is within a few percent of its peak and the wheel is stable.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from traction_control.control.settings import ReferenceSlip as ReferenceSlipSettings
from traction_control.model.tire import full_mf_peak_kappa, kappa_to_sigma
from traction_control.params import Tire


class ReferenceSlipMap:
    """Evaluates eq. (18) for arrays of mu and loads.

    Args:
        tire: the tyre's Magic Formula coefficients.
        settings: fraction of the peak and the lowest admissible mu.
    """

    _LOADS_N = np.linspace(300.0, 12000.0, 118)

    def __init__(self, tire: Tire, settings: ReferenceSlipSettings) -> None:
        self.settings = settings
        self._kappa_peak_mu1 = np.array([full_mf_peak_kappa(fz, 1.0, tire) for fz in self._LOADS_N])

    def __call__(self, mu: Any, fz: Any) -> np.ndarray:
        """sigma_ref [-] for friction ``mu`` [-] and vertical load ``fz`` [N] (broadcast)."""
        mu = np.maximum(np.asarray(mu, dtype=float), self.settings.min_mu)
        kappa_peak = mu * np.interp(fz, self._LOADS_N, self._kappa_peak_mu1)
        return self.settings.fraction_of_peak * kappa_to_sigma(kappa_peak)

    def peak_sigma(self, mu: Any, fz: Any) -> np.ndarray:
        """Slip ratio of the force peak [-] (the reference before the fraction)."""
        return self(mu, fz) / self.settings.fraction_of_peak
