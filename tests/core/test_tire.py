"""The tyre: full Magic Formula peak, the simplified formula (8)-(12) and its fit, eq. (18)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.model.tire import (SimplifiedMF, full_mf_force, full_mf_peak_kappa,
                                         kappa_to_sigma, sigma_to_kappa, slip_stiffness)


@pytest.mark.parametrize("fz", [2500.0, 3700.0, 5000.0])
@pytest.mark.parametrize("mu", [0.2, 0.3, 0.6, 1.0])
def test_full_mf_peak_is_the_argmax(setup, fz: float, mu: float) -> None:
    tire = setup.vehicle.tire
    kappa = np.linspace(0.0, 0.5, 200001)
    force = full_mf_force(kappa, fz, mu, tire)
    assert full_mf_peak_kappa(fz, mu, tire) == pytest.approx(kappa[np.argmax(force)], abs=3e-6)


def test_peak_force_is_d_and_scales_with_mu(setup) -> None:
    tire = setup.vehicle.tire
    fz = tire.nominal_load_n
    for mu in (0.3, 1.0):
        peak = full_mf_force(full_mf_peak_kappa(fz, mu, tire), fz, mu, tire)
        assert peak == pytest.approx(mu * tire.pDx1 * fz, rel=1e-9)


def test_peak_kappa_is_proportional_to_mu(setup) -> None:
    """B = K / (C D) with D ~ mu and K independent of mu: the paper's (11)-(12) in kappa."""
    tire = setup.vehicle.tire
    k1 = full_mf_peak_kappa(3500.0, 1.0, tire)
    assert full_mf_peak_kappa(3500.0, 0.3, tire) == pytest.approx(0.3 * k1, rel=1e-9)


def test_slip_stiffness_is_the_initial_slope(setup) -> None:
    tire = setup.vehicle.tire
    fz, dk = 3600.0, 1e-7
    slope = (full_mf_force(dk, fz, 0.3, tire) - full_mf_force(-dk, fz, 0.3, tire)) / (2 * dk)
    assert slope == pytest.approx(float(slip_stiffness(fz, tire)), rel=1e-6)


def test_slip_conversions_are_inverse() -> None:
    sigma = np.linspace(0.0, 0.9, 10)
    assert np.allclose(kappa_to_sigma(sigma_to_kappa(sigma)), sigma)


def test_simplified_peak_formula() -> None:
    mf = SimplifiedMF(b0=10.0, c0=1.6, d0=1.2)
    sigma = np.linspace(0.0, 0.5, 500001)
    for mu in (0.3, 1.0):
        values = mf.force_coefficient(sigma, mu)
        assert mf.peak_sigma(mu) == pytest.approx(sigma[np.argmax(values)], abs=2e-6)
        assert np.max(values) == pytest.approx(1.2 * mu, rel=1e-9)


def test_fit_matches_the_tyre_near_its_peak(setup) -> None:
    """The model's peak slip stays within 10 % and its peak force within 2 % of the tyre's."""
    tire = setup.vehicle.tire
    fz = setup.vehicle.static_front_wheel_load_n
    mf = SimplifiedMF.fit(tire, fz)
    for mu in (0.2, 0.3, 0.5, 1.0):
        true_peak_sigma = kappa_to_sigma(full_mf_peak_kappa(fz, mu, tire))
        assert mf.peak_sigma(mu) == pytest.approx(true_peak_sigma, rel=0.10)
        true_peak = full_mf_force(full_mf_peak_kappa(fz, mu, tire), fz, mu, tire) / fz
        assert mf.d0 * mu == pytest.approx(true_peak, rel=0.02)


def test_reference_slip_is_a_fraction_of_the_peak(setup) -> None:
    ref = ReferenceSlipMap(setup.vehicle.tire, setup.controller.reference_slip)
    fraction = setup.controller.reference_slip.fraction_of_peak
    tire = setup.vehicle.tire
    for fz in (3000.0, 3700.0):
        for mu in (0.3, 1.0):
            expected = fraction * kappa_to_sigma(full_mf_peak_kappa(fz, mu, tire))
            assert float(ref(mu, fz)) == pytest.approx(expected, rel=1e-3)
    # broadcasting over the horizon, and the lowest mu used
    values = ref(np.array([[0.3, 1.0], [0.0, 0.3]]), np.array([[3500.0], [3500.0]]))
    assert values.shape == (2, 2)
    assert values[1, 0] == pytest.approx(float(ref(setup.controller.reference_slip.min_mu, 3500.0)))
    assert math.isfinite(values[1, 0]) and values[1, 0] > 0
