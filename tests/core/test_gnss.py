"""GNSS: the road's frame, the receiver model, and the estimator's aiding of S with fixes
that come late, wander, or are wrong."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from traction_control.errors import ScenarioError
from traction_control.estimation.gnss import GnssFix, GnssReading, PositionAiding, match_to_road
from traction_control.estimation.road_frame import RoadFrame, load_road_frame
from traction_control.estimation.speed import SensorSample, SpeedEstimator
from traction_control.friction.map import FrictionMap
from traction_control.model.plant import Plant
from traction_control.paths import scenario_file
from traction_control.sim.experiment import run
from traction_control.sim.scenario import parse_scenario
from traction_control.sim.sensors import Sensors

WGS84_MERIDIAN_M_PER_DEG_AT_51N = 111_253.0  # M(51.243 deg) pi / 180, to a metre


def test_the_road_frame_maps_distance_to_the_ellipsoid_and_back() -> None:
    north = RoadFrame(51.243, -0.589, 0.0)
    lat, lon = north.to_geodetic(1000.0)
    assert lon == pytest.approx(-0.589, abs=1e-12)
    assert (lat - 51.243) * WGS84_MERIDIAN_M_PER_DEG_AT_51N == pytest.approx(1000.0, abs=0.01)
    # left of a road heading north is west; of one heading east, north
    assert north.to_geodetic(0.0, 10.0)[1] < -0.589
    assert RoadFrame(51.243, -0.589, 90.0).to_geodetic(0.0, 10.0)[0] > 51.243
    road = load_road_frame()
    rng = np.random.default_rng(3)
    for s, y in zip(rng.uniform(-5000, 5000, 50), rng.uniform(-30, 30, 50), strict=True):
        back = road.to_road(*road.to_geodetic(float(s), float(y)))
        assert back == pytest.approx((s, y), abs=1e-6)
    assert north.along_variance_m2(4.0, 1.0) == pytest.approx(1.0)
    assert RoadFrame(51.243, -0.589, 90.0).along_variance_m2(4.0, 1.0) == pytest.approx(4.0)
    # heading 45 deg: along = (east + north) / sqrt 2, so its variance is (4 + 1 + 2 c) / 2
    assert RoadFrame(51.243, -0.589, 45.0).along_variance_m2(4.0, 1.0, 1.5) == pytest.approx(4.0)
    assert all(map(math.isnan, road.to_road(math.inf, 0.0)))


def _estimator(setup, **gnss) -> SpeedEstimator:
    settings = dataclasses.replace(setup.estimator,
                                   gnss=dataclasses.replace(setup.estimator.gnss, **gnss))
    return SpeedEstimator(setup.vehicle, settings, 20.0)


def _drive(estimator: SpeedEstimator, t0: float, t1: float, speed: float = 20.0,
           step: float = 0.005) -> float:
    """Samples of a car at a constant ``speed`` from t0 to t1; returns the last estimate of S."""
    omega = np.full(4, speed / estimator.radius)
    state = None
    for k in range(int(round((t1 - t0) / step)) + 1):
        state = estimator.update(SensorSample(t0 + k * step, omega, 0.0, 0.0))
    assert state is not None
    return state.position_m


def test_a_late_fix_corrects_s_as_of_its_stamp_and_acts_at_stamp_plus_the_delay(setup) -> None:
    """The car started 7 m into the road, which dead reckoning cannot know; a perfect fix
    valid at 1.0 s that arrives 0.3 s late puts S right, not 0.3 s x 20 m/s behind."""
    estimator = _estimator(setup, initial_std_m=10.0, apply_delay_s=0.1)
    assert _drive(estimator, 0.0, 1.3) == pytest.approx(26.0)
    assert estimator.add_fix(GnssFix(1.0, 27.0, 0.0, 1e-4)) is None
    position = _drive(estimator, 1.305, 1.305)
    assert position == pytest.approx(7.0 + 20.0 * 1.305, abs=0.01)
    # an early fix waits for its time: nothing at 1.995 s, the correction at 2.0 s
    estimator = _estimator(setup, initial_std_m=10.0, apply_delay_s=0.1)
    _drive(estimator, 0.0, 1.0)
    estimator.add_fix(GnssFix(1.9, 7.0 + 38.0, 0.0, 1e-4))
    assert _drive(estimator, 1.005, 1.995) == pytest.approx(39.9)
    assert _drive(estimator, 2.0, 2.0) == pytest.approx(47.0, abs=0.01)
    assert estimator.aiding.applied == 1


@pytest.mark.parametrize("fix,field", [
    (GnssFix(1.0, 20.0, 0.0, 1.0, has_fix=False), "no fix"),
    (GnssFix(1.0, math.nan, 0.0, 1.0), "position_m"),
    (GnssFix(math.inf, 20.0, 0.0, 1.0), "time_s"),
    (GnssFix(1.0, 20.0, 0.0, -1.0), "position_var_m2=-1.0"),
    (GnssFix(1.0, 20.0, 50.0, 1.0), "lateral_m=50.0"),
], ids=["no-fix", "nan", "inf-time", "negative-variance", "off-the-road"])
def test_a_bad_fix_is_refused_with_its_field_and_changes_nothing(setup, fix, field) -> None:
    estimator = _estimator(setup)
    _drive(estimator, 0.0, 1.0)
    reason = estimator.add_fix(fix)
    assert reason is not None and field in reason
    assert _drive(estimator, 1.005, 2.0) == pytest.approx(40.0)
    assert sum(estimator.aiding.refused.values()) == 1 and estimator.aiding.applied == 0


def test_an_outlier_is_refused_but_five_in_a_row_restart_the_filter_on_them(setup) -> None:
    """One fix 30 m ahead is multipath; a run of them means dead reckoning is what is wrong
    (locked wheels carry S with them)."""
    estimator = _estimator(setup, reset_after_refused=5, apply_delay_s=0.0)
    _drive(estimator, 0.0, 1.0)
    estimator.add_fix(GnssFix(1.0, 50.0, 0.0, 1.0))
    assert _drive(estimator, 1.005, 1.5) == pytest.approx(30.0)
    assert estimator.aiding.refused["outside the gate"] == 1
    for k in range(5):
        t = 1.6 + 0.1 * k
        estimator.add_fix(GnssFix(t, 20.0 * t + 30.0, 0.0, 1.0))
        position = _drive(estimator, t - 0.095, t)
    assert estimator.aiding.resets == 1
    assert position == pytest.approx(20.0 * 2.0 + 30.0, abs=1e-6)


def test_fixes_bound_a_long_drives_drift() -> None:
    """10 km at 30 m/s, dead reckoning 0.1 % short (10 m at the end); fixes at 10 Hz with a
    1.5 m error that wanders over 20 s. The estimate stays within about a metre of the truth;
    the filter that knows the wandering does better than one that took the fixes as white
    (tau = 0), which follows their error."""
    def errors(correlation_s: float, seed: int) -> tuple[float, float]:
        aiding = PositionAiding(_settings(error_correlation_s=correlation_s))
        rng, dt, a = np.random.default_rng(seed), 0.1, math.exp(-0.1 / 20.0)
        error, misses = rng.standard_normal() * 1.5, []
        for k in range(1, 3334):
            t = k * dt
            aiding.step(t, 0.999 * 30.0 * t, 0.999 * 30.0 * dt)
            misses.append(0.999 * 30.0 * t + aiding.offset_m - 30.0 * t)
            error = a * error + math.sqrt(1 - a * a) * 1.5 * rng.standard_normal()
            assert aiding.offer(GnssFix(t, 30.0 * t + error, 0.0, 1.5**2)) is None
        return misses[-1], float(np.sqrt(np.mean(np.square(misses[600:]))))

    matched = [errors(20.0, seed) for seed in range(8)]
    white = [errors(0.0, seed) for seed in range(8)]
    assert max(abs(final) for final, _ in matched) < 2.0  # dead reckoning: 10 m
    assert np.mean([rms for _, rms in matched]) < 1.5
    assert np.mean([rms for _, rms in matched]) < np.mean([rms for _, rms in white])


def _settings(**changes):
    from traction_control.estimation.speed import load_estimator_settings
    return dataclasses.replace(load_estimator_settings().gnss, apply_delay_s=0.0, **changes)


def test_the_receiver_does_not_change_the_other_sensors_noise_and_reports_late(setup) -> None:
    road_map = FrictionMap.from_dicts([], default_mu=1.0)
    settings = setup.sensors.with_gnss(rate_hz=10.0, latency_s=0.05, horizontal_std_m=0.0)
    plain, aided = Sensors(settings, 4), Sensors(settings, 4, load_road_frame())
    plant = Plant(setup.vehicle, road_map, 5e-4, 20.0)
    reports: list[tuple[float, GnssReading]] = []
    for _ in range(60):
        a, b = plain.sample(plant), aided.sample(plant)
        np.testing.assert_array_equal(a.omega, b.omega)
        assert a.accel_mps2 == b.accel_mps2
        assert plain.gnss_reports(plant) == []
        reports += [(plant.time_s, r) for r in aided.gnss_reports(plant)]
        plant.advance(0.0, 10)
    assert [round(r.time_s, 6) for _, r in reports] == [0.0, 0.1, 0.2]
    assert all(at == pytest.approx(r.time_s + 0.05) for at, r in reports)
    fix = match_to_road(reports[1][1], load_road_frame())
    assert fix.lateral_m == pytest.approx(0.0, abs=1e-6) and fix.position_var_m2 == 0.0
    assert 1.9 < fix.position_m < 2.1  # 20 m/s x 0.1 s, the plant's own position then


def _endurance(seed: int, gnss: dict | None) -> dict:
    data = yaml.safe_load(scenario_file("endurance-60s").read_text(encoding="utf-8"))
    data["seed"] = seed
    if gnss is not None:
        data["gnss"] = gnss
    return data


def test_an_rtk_receiver_keeps_s_within_centimetres_over_endurance_60s(setup) -> None:
    """Dead reckoning ends about 1.08 m short after 1938 m; a receiver with 2 cm errors
    keeps the estimate within 5 cm all the way."""
    traces = [run(setup, parse_scenario(_endurance(5, gnss), "endurance-60s"), "preview").trace
              for gnss in (None, {"horizontal_std_m": 0.02})]
    errors = [t["position_est_m"] - t["position_m"] for t in traces]
    assert -1.2 < errors[0][-1] < -0.9
    assert np.max(np.abs(errors[1])) < 0.05


def test_the_receiver_bounds_the_error_over_the_long_drive(setup) -> None:
    """long-drive-gnss: 10.8 km in 300 s. Dead reckoning ends 5.5 m short; with the
    scenario's receiver (1.5 m errors wandering over 20 s) S ends within a metre."""
    data = yaml.safe_load(scenario_file("long-drive-gnss").read_text(encoding="utf-8"))
    aided = run(setup, parse_scenario(data, "long-drive-gnss"), "preview").trace
    del data["gnss"]
    alone = run(setup, parse_scenario(data, "long-drive"), "preview").trace
    error_aided = aided["position_est_m"] - aided["position_m"]
    error_alone = alone["position_est_m"] - alone["position_m"]
    assert alone["position_m"][-1] > 10_000.0
    assert error_alone[-1] < -4.0 and abs(error_aided[-1]) < 1.5
    assert np.sqrt(np.mean(error_aided**2)) < 0.5 * np.sqrt(np.mean(error_alone**2))


@pytest.mark.parametrize("gnss,message", [
    ({"rate_hz": 0.0}, "gnss: rate_hz=0.0: expected a number in [0.1, 100.0]"),
    ({"std_m": 1.0}, "gnss: unknown key(s) ['std_m']"),
    ([1.0], "gnss: expected a mapping"),
])
def test_a_scenarios_bad_receiver_is_refused_naming_the_field(gnss, message) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_endurance(5, gnss), "x")
    assert message in str(err.value)
