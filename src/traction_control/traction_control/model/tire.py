"""Longitudinal tyre force: the plant's full Magic Formula and the paper's simplified one.

Slip conventions (both are used, and named):

* ``kappa`` - SAE/Pacejka practical slip ``(omega R - V) / |V|``, the input of the
  full Magic Formula of the plant;
* ``sigma`` - the paper's slip ratio ``s / (omega R)`` of eq. (9), bounded by 1 in
  traction; ``sigma = kappa / (1 + kappa)`` when the wheel drives.

Friction enters as the road scaling ``mu`` (Pacejka's lambda_mu; 1.0 on dry tarmac).
It scales the peak D and leaves the slip stiffness K unchanged, so B = K / (C D)
scales as 1 / mu: exactly the paper's eq. (11)-(12).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from traction_control.model.mathops import NUMPY
from traction_control.params import Tire


def full_mf_force(kappa: Any, fz: Any, mu: Any, tire: Tire, ops: Any = NUMPY) -> Any:
    """Pure longitudinal force of the Pacejka 2002 Magic Formula [N].

    Args:
        kappa: practical longitudinal slip [-] (float, array or CasADi symbol).
        fz: vertical load [N], > 0.
        mu: road friction scaling lambda_mu [-], > 0.
        tire: Magic Formula coefficients.
        ops: :mod:`traction_control.model.mathops` namespace matching the arguments.

    Returns:
        F_x [N], positive in traction.
    """
    fz = ops.max(fz, 1.0)
    dfz = (fz - tire.nominal_load_n) / tire.nominal_load_n
    c = tire.pCx1
    d = mu * (tire.pDx1 + tire.pDx2 * dfz) * fz
    e = ops.min((tire.pEx1 + tire.pEx2 * dfz + tire.pEx3 * dfz**2)
                * (1.0 - tire.pEx4 * ops.sign(kappa)), 1.0)
    k = slip_stiffness(fz, tire, ops)
    b = k / (c * d)
    bk = b * kappa
    return d * ops.sin(c * ops.atan(bk - e * (bk - ops.atan(bk))))


def slip_stiffness(fz: Any, tire: Tire, ops: Any = NUMPY) -> Any:
    """Longitudinal slip stiffness K_x = dF_x/dkappa at kappa = 0 [N] (independent of mu)."""
    dfz = (fz - tire.nominal_load_n) / tire.nominal_load_n
    return fz * (tire.pKx1 + tire.pKx2 * dfz) * ops.exp(tire.pKx3 * dfz)


def relaxation_length(fz: Any, tire: Tire, ops: Any = NUMPY) -> Any:
    """Longitudinal relaxation length sigma_kappa = K_x / carcass stiffness [m]."""
    return slip_stiffness(fz, tire, ops) / tire.carcass_stiffness_npm


def full_mf_peak_kappa(fz: float, mu: float, tire: Tire) -> float:
    """Practical slip at which the full Magic Formula force peaks [-].

    The peak is where C atan(phi) = pi/2 with phi = B k - E (B k - atan(B k)); phi is
    monotonic in k for E < 1, so a few Newton steps on k solve it.
    """
    fz = max(fz, 1.0)
    dfz = (fz - tire.nominal_load_n) / tire.nominal_load_n
    c = tire.pCx1
    d = mu * (tire.pDx1 + tire.pDx2 * dfz) * fz
    e = min((tire.pEx1 + tire.pEx2 * dfz + tire.pEx3 * dfz**2) * (1.0 - tire.pEx4), 1.0)
    b = float(slip_stiffness(fz, tire)) / (c * d)
    target = math.tan(math.pi / (2.0 * c))
    x = target  # x = B k
    for _ in range(50):
        phi = x - e * (x - math.atan(x))
        dphi = 1.0 - e * (1.0 - 1.0 / (1.0 + x * x))
        step = (phi - target) / dphi
        x -= step
        if abs(step) < 1e-12:
            break
    return x / b


def kappa_to_sigma(kappa: Any) -> Any:
    """Practical slip -> the paper's slip ratio (eq. 9) for a driving wheel."""
    return kappa / (1.0 + kappa)


def sigma_to_kappa(sigma: Any) -> Any:
    """The paper's slip ratio (eq. 9) -> practical slip, for 0 <= sigma < 1."""
    return sigma / (1.0 - sigma)


@dataclasses.dataclass(frozen=True)
class SimplifiedMF:
    """The paper's simplified Magic Formula, eq. (8) with the scaling (11)-(12).

    ``mu_x = D0 mu sin(C0 atan(B0 / mu * sigma))``; the nominal coefficients
    B0, C0, D0 (high friction, identical left and right) are fitted to the full tyre.
    """

    b0: float
    c0: float
    d0: float

    def force_coefficient(self, sigma: Any, mu: Any, sin: Any = np.sin,
                          atan: Any = np.arctan) -> Any:
        """mu_x,Fj of eq. (8) with B, D of eq. (11)-(12); works on floats, arrays, CasADi."""
        return self.d0 * mu * sin(self.c0 * atan(self.b0 / mu * sigma))

    def peak_sigma(self, mu: float) -> float:
        """Slip ratio of the force peak: tan(pi / (2 C0)) mu / B0 [-]."""
        return math.tan(math.pi / (2.0 * self.c0)) * mu / self.b0

    @classmethod
    def fit(cls, tire: Tire, fz: float,
            mus: tuple[float, ...] = (0.2, 0.3, 0.5, 0.75, 1.0)) -> "SimplifiedMF":
        """Least-squares fit of (8)-(12) to the full Magic Formula at load ``fz``.

        The paper's scaling B = B0 / mu is exact for the full formula in practical slip
        kappa, but the model works in sigma = kappa / (1 + kappa), where the peak moves
        less than in proportion to mu. A fit at mu = 1 alone puts the model's low-mu
        peak 12 % too early (0.038 against 0.043 at mu = 0.3), right where the reference
        slip lies. The fit therefore spans several friction levels, each curve from zero
        to twice its peak slip and normalised by its peak force, so that every level
        weighs the same and the rising branch and peak - where the controller works -
        dominate.
        """
        from scipy.optimize import least_squares

        grids, targets, levels = [], [], []
        for mu in mus:
            peak = kappa_to_sigma(full_mf_peak_kappa(fz, mu, tire))
            sigma = np.linspace(0.0, 2.0 * peak, 80)
            force = full_mf_force(sigma_to_kappa(sigma), fz, mu, tire) / fz
            grids.append(sigma)
            targets.append(force / np.max(force))
            levels.append(np.full(sigma.shape, mu))
        sigma, target = np.concatenate(grids), np.concatenate(targets)
        mu_grid = np.concatenate(levels)
        norm = np.concatenate([
            np.full(g.shape, np.max(full_mf_force(sigma_to_kappa(g), fz, m, tire)) / fz)
            for g, m in zip(grids, mus, strict=True)])
        k0 = float(slip_stiffness(fz, tire)) / fz

        def residual(theta: np.ndarray) -> np.ndarray:
            b, c, d = theta
            model = d * mu_grid * np.sin(c * np.arctan(b / mu_grid * sigma))
            return model / norm - target

        c_init, d_init = tire.pCx1, tire.pDx1
        sol = least_squares(residual, x0=[k0 / (c_init * d_init), c_init, d_init],
                            bounds=([1.0, 1.0, 0.1], [100.0, 2.5, 3.0]))
        b, c, d = (float(v) for v in sol.x)
        return cls(b0=b, c0=c, d0=d)
