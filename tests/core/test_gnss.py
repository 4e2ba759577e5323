"""GNSS: the road's frame, the receiver model, and the estimator's aiding of S with fixes
that come late, wander, or are wrong."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import yaml

from traction_control.analysis.metrics import compute_metrics
from traction_control.analysis.trace import Trace
from traction_control.errors import ScenarioError
from traction_control.estimation.gnss import GnssFix, PositionAiding, match_to_road
from traction_control.estimation.gnss_speed import GnssSpeed, GnssVelocityReading, speed_along_road
from traction_control.estimation.road_frame import RoadFrame, load_road_frame
from traction_control.estimation.speed import SensorSample, SpeedEstimator
from traction_control.estimation.wheel_scale import WheelScale
from traction_control.friction.map import FrictionMap
from traction_control.model.plant import Plant
from traction_control.paths import scenario_file
from traction_control.sim.experiment import run, write_run
from traction_control.sim.scenario import load_scenario, parse_scenario
from traction_control.sim.sensors import GnssReport, Sensors

WGS84_MERIDIAN_M_PER_DEG_AT_51N = 111_253.0  # M(51.243 deg) pi / 180, to a metre


def test_the_road_frame_maps_distance_to_the_ellipsoid_and_back() -> None:
    north = RoadFrame.straight(51.243, -0.589, 0.0)
    lat, lon = north.to_geodetic(1000.0)
    assert lon == pytest.approx(-0.589, abs=1e-12)
    assert (lat - 51.243) * WGS84_MERIDIAN_M_PER_DEG_AT_51N == pytest.approx(1000.0, abs=0.01)
    # left of a road heading north is west; of one heading east, north
    assert north.to_geodetic(0.0, 10.0)[1] < -0.589
    assert RoadFrame.straight(51.243, -0.589, 90.0).to_geodetic(0.0, 10.0)[0] > 51.243
    road = load_road_frame()
    rng = np.random.default_rng(3)
    for s, y in zip(rng.uniform(-5000, 5000, 50), rng.uniform(-30, 30, 50), strict=True):
        back = road.to_road(*road.to_geodetic(float(s), float(y)))
        assert back == pytest.approx((s, y), abs=1e-6)
    assert north.along_variance_m2(4.0, 1.0) == pytest.approx(1.0)
    east = RoadFrame.straight(51.243, -0.589, 90.0)
    assert east.along_variance_m2(4.0, 1.0) == pytest.approx(4.0)
    # heading 45 deg: along = (east + north) / sqrt 2, so its variance is (4 + 1 + 2 c) / 2
    diagonal = RoadFrame.straight(51.243, -0.589, 45.0)
    assert diagonal.along_variance_m2(4.0, 1.0, 1.5) == pytest.approx(4.0)
    assert all(map(math.isnan, road.to_road(math.inf, 0.0)))


def test_a_polyline_road_maps_distance_along_its_bends_and_back() -> None:
    """winding-road-gnss's line (125 pieces of 20 m, turning up to 7 deg at a point): on
    the line S goes to the Earth and back to 1e-6 m, also before the first point and past
    the last (the end pieces go on); beside it, to within the bend's share of the offset;
    a velocity along the road at a bend is the road's direction there."""
    road = load_scenario("winding-road-gnss").road_frame()
    assert road.length_m == pytest.approx(2500.0, abs=0.01)
    rng = np.random.default_rng(5)
    for s in rng.uniform(-100.0, 2600.0, 200):
        assert road.to_road(*road.to_geodetic(float(s))) == pytest.approx((s, 0.0), abs=1e-6)
    worst = 0.0
    for s, y in zip(rng.uniform(0.0, 2500.0, 200), rng.uniform(-5.0, 5.0, 200), strict=True):
        back_s, back_y = road.to_road(*road.to_geodetic(float(s), float(y)))
        worst = max(worst, abs(back_s - s))
        assert abs(back_s - s) <= abs(y) * math.tan(math.radians(7.1)) + 1e-6
        assert abs(back_y) == pytest.approx(abs(y), abs=abs(y) * 0.01 + 1e-6)
    assert worst > 0.01  # some fell beside a bend (so the bound above was tested)
    # the piece from 200 to 220 m heads as the profile at its middle: 104.86 deg
    east, north = road.plane_axes(10.0, 0.0, 210.0)
    heading = 60.0 + 45.0 * math.sin(2.0 * math.pi * 210.0 / 800.0)
    assert math.degrees(math.atan2(east, north)) == pytest.approx(heading, abs=0.01)
    assert road.road_axes(east, north, 210.0) == pytest.approx((10.0, 0.0))
    assert road.road_axes(east, north, 800.0)[0] < 7.5  # a piece of another direction


def test_gnss_speed_along_a_bend_is_the_ground_speed(setup) -> None:
    """At the sharpest bend (400 m: 7.07 deg) with S estimated a piece ahead, the component
    along that piece's direction is 0.76 % low; the ground speed, signed by that component,
    is not. Below 1 m/s (the course is noise there) it is the component."""
    road = load_scenario("winding-road-gnss").road_frame()
    east, north = road.plane_axes(30.0, 0.0, 390.0)
    reading = GnssVelocityReading(1.0, east, north, 0.0025, 0.0025)
    assert speed_along_road(reading, road, 410.0).speed_mps == pytest.approx(30.0)
    assert road.road_axes(east, north, 410.0)[0] == pytest.approx(
        30.0 * math.cos(math.radians(7.07)), abs=0.01)
    backwards = GnssVelocityReading(1.0, -east, -north, 0.0025, 0.0025)
    assert speed_along_road(backwards, road, 410.0).speed_mps == pytest.approx(-30.0)
    slow = GnssVelocityReading(1.0, 0.0, 0.5, 0.0025, 0.0025)
    # the first piece heads as the profile at 10 m (to the file's 1e-8 deg points)
    assert speed_along_road(slow, road, 0.0).speed_mps == pytest.approx(0.5 * math.cos(
        math.radians(60.0 + 45.0 * math.sin(2 * math.pi * 10.0 / 800.0))), abs=1e-4)
    assert speed_along_road(reading, road, 410.0).speed_var_m2s2 == pytest.approx(0.0025)
    # north-east at 45 deg: the speed's variance is (var_e + var_n + 2 cov) / 2, both ways
    diagonal = RoadFrame.straight(51.243, -0.589, 45.0)
    for speed in (20.0, 0.5):
        correlated = GnssVelocityReading(1.0, speed / math.sqrt(2), speed / math.sqrt(2),
                                         0.004, 0.001, 0.0015)
        assert speed_along_road(correlated, diagonal, 0.0).speed_var_m2s2 == pytest.approx(
            0.004)


def test_the_receiver_and_the_estimator_follow_a_winding_road(setup) -> None:
    """winding-road-gnss with an RTK receiver: fixes and speeds from the bends keep S
    within four of the receiver's 2 cm and V as on a straight road, with no wheel left
    out (before the ground speed, one bend's speed error left them out for 0.3 s)."""
    data = yaml.safe_load(scenario_file("winding-road-gnss").read_text(encoding="utf-8"))
    data["gnss"] = {"horizontal_std_m": 0.02}
    winding = run(setup, parse_scenario(data, "winding"), "preview").trace
    del data["geometry"]
    straight = run(setup, parse_scenario(data, "straight"), "preview").trace
    for trace in (winding, straight):
        error = trace["position_est_m"] - trace["position_m"]
        assert np.max(np.abs(error)) < 4 * 0.02
    assert winding["position_m"][-1] > 1500.0
    speed_error = [np.max(np.abs(t["speed_est_mps"] - t["speed_mps"])) for t in (winding,
                                                                                straight)]
    assert speed_error[0] < 0.05 and speed_error[0] == pytest.approx(speed_error[1], abs=0.01)


def _hairpin(radius_m: float, leg_m: float = 300.0) -> list[list[float]]:
    """A road north for ``leg_m``, a half circle of ``radius_m`` to the east and back south
    (legs 2 radius_m apart) as WGS84 points."""
    plane = RoadFrame.straight(51.243, -0.589, 0.0)
    points = [(0.0, float(n)) for n in np.arange(0.0, leg_m + 1e-9, 20.0)]
    points += [(radius_m * (1.0 - math.cos(a)), leg_m + radius_m * math.sin(a))
               for a in np.linspace(0.0, math.pi, 13)[1:]]
    points += [(2.0 * radius_m, float(n)) for n in np.arange(leg_m - 20.0, -1e-9, -20.0)]
    return [list(plane.geodetic(east, north)) for east, north in points]


def test_a_fix_near_a_hairpins_other_leg_is_matched_to_the_leg_the_car_is_on() -> None:
    """Legs 12 m apart: a fix 7 m off the way back, towards the way out, is nearest the way
    out (S 219 m short); matched near the estimate of S, it is on the way back."""
    road = RoadFrame.through(_hairpin(6.0))
    turn = road.length_m - 300.0  # S where the way back starts
    east, north = road.point(turn + 100.0)
    fix = road.geodetic(east - 7.0, north)
    assert road.to_road(*fix)[0] == pytest.approx(200.0, abs=0.1)
    s, lateral = road.to_road(*fix, near_m=turn + 98.0, within_m=100.0)
    assert s == pytest.approx(turn + 100.0, abs=1e-6) and lateral == pytest.approx(-7.0)
    # a straight road has no other leg: the window changes nothing
    straight = load_road_frame()
    far = straight.to_geodetic(500.0, 3.0)
    assert straight.to_road(*far, near_m=0.0, within_m=100.0) == pytest.approx((500.0, 3.0))


def test_on_a_hairpin_the_fixes_stay_on_the_cars_leg(setup) -> None:
    """40 s over a hairpin with legs 6 m apart and a receiver of 4 m: matched near the
    estimate, S stays within a metre; matched to the nearest point of the whole road,
    fixes land on the other leg, five in a row restart the position filter there, and S
    is hundreds of metres off."""
    data = _endurance(1, {"horizontal_std_m": 4.0})
    data.update(duration_s=40.0, initial_speed_mps=10.0,
                driver={"pedal": 0.15, "start_s": 0.0, "ramp_s": 1.0},
                geometry={"points": _hairpin(3.0)})
    errors = []
    for window in (100.0, 1e6):
        gnss = dataclasses.replace(setup.estimator.gnss, match_window_m=window)
        changed = dataclasses.replace(setup, estimator=dataclasses.replace(setup.estimator,
                                                                           gnss=gnss))
        trace = run(changed, parse_scenario(data, "hairpin"), "preview").trace
        errors.append(np.max(np.abs(trace["position_est_m"] - trace["position_m"])))
        if window == 100.0:
            assert trace["position_m"][-1] > 620.0  # both legs driven
    assert errors[0] < 1.0 and errors[1] > 100.0


@pytest.mark.parametrize("geometry,message", [
    ({"points": [[51.0, 0.0]]}, "geometry: points: expected a list of at least 2"),
    ({"points": [[51.0, 0.0], [95.0, 0.0]]}, "geometry: points[1]=[95.0, 0.0]: expected"),
    ({"points": [[51.0, 0.0], [51.0, 0.0]]}, "geometry: points[1]: 0.000 m from the point"),
    ({"points": [[51.0, 0.0], [51.1, 0.0]], "heading_deg": 3.0}, "unknown key(s) ['heading_deg']"),
    ({"origin_lat_deg": 51.0, "origin_lon_deg": 0.0}, "geometry.heading_deg: missing"),
])
def test_a_bad_road_geometry_is_refused_naming_the_field(geometry, message) -> None:
    data = _endurance(5, {})
    data["geometry"] = geometry
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "x")
    assert message in str(err.value)


def _estimator(setup, initial_speed_mps: float = 20.0, **gnss) -> SpeedEstimator:
    settings = dataclasses.replace(setup.estimator,
                                   gnss=dataclasses.replace(setup.estimator.gnss, **gnss))
    return SpeedEstimator(setup.vehicle, settings, initial_speed_mps)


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
            aiding.step(t, 0.999 * 30.0 * t, 0.999 * 30.0 * dt, 0.001**2)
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
    settings = setup.sensors.with_gnss(rate_hz=10.0, latency_s=0.05, horizontal_std_m=0.0,
                                       speed_std_mps=0.0)
    plain, aided = Sensors(settings, 4), Sensors(settings, 4, load_road_frame())
    plant = Plant(setup.vehicle, road_map, 5e-4, 20.0)
    reports: list[tuple[float, GnssReport]] = []
    plant_speeds = []  # at each 5 ms sample
    for _ in range(60):
        plant_speeds.append(plant.speed_mps)
        a, b = plain.sample(plant), aided.sample(plant)
        np.testing.assert_array_equal(a.omega, b.omega)
        assert a.accel_mps2 == b.accel_mps2
        assert plain.gnss_reports(plant) == []
        reports += [(plant.time_s, r) for r in aided.gnss_reports(plant)]
        plant.advance(0.0, 10)
    assert [round(r.time_s, 6) for _, r in reports] == [0.0, 0.1, 0.2]
    assert all(at == pytest.approx(r.time_s + 0.05) for at, r in reports)
    fix = match_to_road(reports[1][1].position, load_road_frame())
    assert fix.lateral_m == pytest.approx(0.0, abs=1e-6) and fix.position_var_m2 == 0.0
    assert 1.9 < fix.position_m < 2.1  # 20 m/s x 0.1 s, the plant's own position then
    speed = speed_along_road(reports[1][1].velocity, load_road_frame(), 0.0)
    assert speed.speed_mps == pytest.approx(plant_speeds[20], abs=1e-9)  # at 0.1 s, exact


def _endurance(seed: int, gnss: dict | None) -> dict:
    data = yaml.safe_load(scenario_file("endurance-60s").read_text(encoding="utf-8"))
    data["seed"] = seed
    if gnss is not None:
        data["gnss"] = gnss
    return data


def test_over_endurance_60s_a_receiver_beats_dead_reckoning_and_rtk_keeps_its_own_error(
        setup) -> None:
    """Dead reckoning ends about 1.08 m short after 1938 m (rms 0.61 m). The scenario's
    receiver (1.5 m errors wandering over 20 s) calibrates the wheels' scale with its speeds,
    and the position filter then trusts the dead reckoning as far as that scale allows: the
    error's rms is under half of dead reckoning's (this seed: 0.91 m, worse than dead
    reckoning, while the filter took the drift as a random walk of 0.002 m^2/m). With 2 cm
    errors the estimate stays within 4 of those standard deviations, its rms within 1.5."""
    traces = [run(setup, parse_scenario(_endurance(5, gnss), "endurance-60s"), "preview").trace
              for gnss in (None, {}, {"horizontal_std_m": 0.02})]
    errors = [t["position_est_m"] - t["position_m"] for t in traces]
    rms = [float(np.sqrt(np.mean(e**2))) for e in errors]
    assert -1.2 < errors[0][-1] < -0.9
    assert rms[1] < 0.5 * rms[0]
    assert np.max(np.abs(errors[2])) < 4 * 0.02
    assert rms[2] < 1.5 * 0.02


def test_the_dead_reckonings_variance_grows_with_the_square_of_the_distance_for_the_scale():
    """Without fixes, d's variance after D metres is P_ee D^2 for the wheels' scale (the same
    residual every metre) plus q D for the random walk, exactly."""
    aiding = PositionAiding(_settings(drift_var_m2_per_m=1e-4, initial_std_m=0.5))
    for k in range(1, 1001):
        aiding.step(0.01 * k, 2.0 * k, 2.0, 3e-4**2)
    assert aiding.variance_m2 == pytest.approx(0.25 + 3e-4**2 * 2000.0**2 + 1e-4 * 2000.0,
                                               rel=1e-12)
    # a fix at the end takes d's share of the innovation by d's variance against its own
    assert aiding.offer(GnssFix(10.0, 2001.0, 0.0, 1.0)) is None
    aiding.step(10.001, 2000.0, 0.0, 3e-4**2)
    p_dd = 0.25 + 0.36 + 0.2
    assert aiding.offset_m == pytest.approx(p_dd / (p_dd + 1.0), rel=1e-7)


def test_the_estimator_reports_the_std_of_s_from_the_wheels_prior_scale(setup) -> None:
    """Without a receiver the wheels' scale keeps its prior (0.1 %): after 1000 m, S's std is
    sqrt((0.001 x 1000)^2 + 1e-4 x 1000) = 1.049 m, as the estimator's counters say."""
    estimator = _estimator(setup)
    assert _drive(estimator, 0.0, 50.0) == pytest.approx(1000.0, rel=1e-6)
    g = setup.estimator.gnss
    expected = math.sqrt((g.wheel_scale_initial_std * 1000.0) ** 2 + g.drift_var_m2_per_m * 1000.0)
    assert expected == pytest.approx(1.049, abs=0.001)
    assert estimator.gnss_counters()["position_std_m"] == pytest.approx(expected, rel=1e-5)


def test_the_receiver_bounds_the_error_over_the_long_drive(setup) -> None:
    """long-drive-gnss: 10.8 km in 300 s. Dead reckoning ends 5.5 m short (rms 3.2 m);
    with the scenario's receiver (1.5 m errors wandering over 20 s) the error's rms is
    under half that, and it ends within two of the receiver's standard deviations. Run
    passive: at half pedal the controller barely acts, and S's figures are preview's to
    the centimetre (README) in half the time."""
    data = yaml.safe_load(scenario_file("long-drive-gnss").read_text(encoding="utf-8"))
    aided = run(setup, parse_scenario(data, "long-drive-gnss"), "passive").trace
    del data["gnss"]
    alone = run(setup, parse_scenario(data, "long-drive"), "passive").trace
    error_aided = aided["position_est_m"] - aided["position_m"]
    error_alone = alone["position_est_m"] - alone["position_m"]
    assert alone["position_m"][-1] > 10_000.0
    assert error_alone[-1] < -4.0 and abs(error_aided[-1]) < 2 * 1.5
    assert np.sqrt(np.mean(error_aided**2)) < 0.5 * np.sqrt(np.mean(error_alone**2))


def test_through_a_tunnel_s_is_dead_reckoned_and_the_fixes_after_it_restore_it(
        setup, tmp_path) -> None:
    """long-drive-gnss with RTK and a 2 km tunnel from 3000 m (passive, as above): with no
    fix in it S is dead reckoning. With the wheels' scale calibrated by the GNSS speeds of
    the first 3 km it is 0.05 m off at the exit; left uncalibrated (their rolling slip of
    -0.05 %), 1.0 m short. Within a second of the exit the fixes have it back within
    their 2 cm."""
    data = yaml.safe_load(scenario_file("long-drive-gnss").read_text(encoding="utf-8"))
    data["gnss"] = {"horizontal_std_m": 0.02, "tunnel_start_m": 3000.0,
                    "tunnel_length_m": 2000.0}
    data["duration_s"] = 160.0  # out of the tunnel at 144 s
    uncalibrated = dataclasses.replace(setup, estimator=dataclasses.replace(
        setup.estimator, gnss=dataclasses.replace(setup.estimator.gnss,
                                                  wheel_scale_initial_std=0.0,
                                                  wheel_scale_walk_per_sqrt_s=0.0)))
    at_exit = []
    for changed in (setup, uncalibrated):
        result = run(changed, parse_scenario(data, "tunnel"), "passive")
        trace = result.trace
        error = trace["position_est_m"] - trace["position_m"]
        entry = int(np.argmax(trace["position_m"] >= 3000.0))
        exit_ = int(np.argmax(trace["position_m"] >= 5000.0))
        assert abs(error[entry]) < 4 * 0.02
        at_exit.append(error[exit_])
        t = trace["time_s"]
        after = (t > t[exit_] + 1.0) & (t < t[exit_] + 10.0)
        assert np.max(np.abs(error[after])) < 4 * 0.02
        speed_error = trace["speed_est_mps"] - trace["speed_mps"]
        assert np.max(np.abs(speed_error[entry:exit_])) < 0.05  # the wheels, trusted again
    assert abs(at_exit[0]) < 0.15 and -2.0 < at_exit[1] < -0.5
    # every epoch in the tunnel was refused as no fix, its velocity as non-finite; the
    # metrics of the last run say so
    assert result.gnss is not None
    in_tunnel = result.gnss["gnss_refused no fix"]
    assert 530 <= in_tunnel <= 550 and result.gnss["gnss_speeds_refused"] == in_tunnel
    assert result.gnss["gnss_restarts"] == 0 and result.gnss["wheels_trusted"] is True
    metrics = write_run(result, tmp_path)
    assert metrics["gnss"]["gnss_refused no fix"] == in_tunnel
    assert json.loads((tmp_path / "metrics.json").read_text(encoding="utf-8"))["gnss"] == \
        pytest.approx(result.gnss)


def test_the_wheels_scale_is_learnt_from_agreeing_gnss_speeds_in_steady_driving(setup) -> None:
    """Wheels reading 0.3 % slow at 25 m/s, GNSS speeds with 0.05 m/s noise at 10 Hz: in
    60 s the scale is within 0.02 % of it; speeds while braking, or under 5 m/s, teach
    nothing."""
    scale = WheelScale(setup.estimator.gnss)
    rng = np.random.default_rng(2)
    for k in range(600):
        gnss = 25.0 + rng.normal(0.0, 0.05)
        scale.update(0.1 * k, scale.correct(25.0 * 0.997), gnss, 0.05**2 + 0.01**2, 0.2)
    assert scale.value == pytest.approx(-0.003, abs=0.0002) and scale.updates == 600
    learnt = scale.value
    scale.update(60.1, scale.correct(20.0), 25.0, 0.0025, -3.0)  # braking: wheels slip
    scale.update(60.2, scale.correct(2.0), 3.0, 0.0025, 0.0)     # too slow
    assert scale.value == learnt and scale.updates == 600
    assert SpeedEstimator(setup.vehicle, setup.estimator, 10.0).wheel_scale.value == 0.0


def _locked_wheels(estimator: SpeedEstimator, gnss_until_s: float) -> np.ndarray:
    """A car braking at 1 m/s^2 from 14 m/s whose wheels lock at 0.5 s (they read 0 until
    2.0 s, then the car's speed again), with exact GNSS speeds at 10 Hz stamped up to
    ``gnss_until_s``. Returns rows of time [s], speed error [m/s], wheels trusted, to 3.0 s."""
    rows, step = [], 0.005
    for k in range(601):
        t = k * step
        speed = 14.0 - 1.0 * t
        wheels = 0.0 if 0.5 <= t < 2.0 else speed
        if k % 20 == 0 and t <= gnss_until_s:
            assert estimator.add_speed(GnssSpeed(t, speed, 0.05**2)) is None
        omega = np.full(4, wheels / estimator.radius)
        state = estimator.update(SensorSample(t, omega, -1.0, 0.0))
        assert state is not None
        rows.append((t, state.speed_mps - speed, estimator.wheels_trusted))
    return np.array(rows)


def test_gnss_speeds_leave_locked_wheels_out_and_take_them_back(setup) -> None:
    """Two sensors cannot tell which is wrong, three can: wheels that jump from V to 0 are
    left out on the sample they lock, V follows the accelerometer and the GNSS speeds, and
    the wheels come back once three GNSS speeds in a row agree with them."""
    alone, aided = _estimator(setup, 14.0), _estimator(setup, 14.0)
    plain = _locked_wheels(alone, gnss_until_s=-1.0)
    rows = _locked_wheels(aided, gnss_until_s=3.0)
    locked = (rows[:, 0] >= 0.5) & (rows[:, 0] < 2.0)
    assert np.max(np.abs(plain[locked, 1])) > 10.0  # the plain filter follows the wheels to 0
    assert np.max(np.abs(rows[locked, 1])) < 0.05 and abs(rows[-1, 1]) < 0.02
    assert not np.any(rows[locked, 2])  # left out from the first locked sample
    back = rows[~rows[:, 2].astype(bool) & (rows[:, 0] >= 2.0), 0]
    assert 2.2 <= back[-1] < 2.45  # the agreements of 2.0, 2.1, 2.2 act at 2.1, 2.2, 2.3
    assert aided.wheels_left_out == 1 and aided.wheels_trusted
    assert aided.speeds_applied == 30 and aided.speeds_refused == 0  # 3.0 s: due at 3.1
    reason = aided.add_speed(GnssSpeed(3.0, math.nan, 0.01))
    assert reason is not None and "speed_mps" in reason and aided.speeds_refused == 1


def test_when_the_gnss_speeds_stop_the_left_out_wheels_are_trusted_again(setup) -> None:
    """The receiver's last speed is stamped 1.0 s (it acts at 1.1 s) while the wheels are
    locked: 0.5 s (``speed_timeout_s``) after that stamp the filter is the plain one again
    and follows the wheels, to 0 and then back to the car's speed, as that one does."""
    estimator = _estimator(setup, 14.0)
    rows = _locked_wheels(estimator, gnss_until_s=1.0)
    plain = _locked_wheels(_estimator(setup, 14.0), gnss_until_s=-1.0)
    trusted_again = rows[(rows[:, 0] > 0.5) & rows[:, 2].astype(bool), 0]
    assert trusted_again[0] == pytest.approx(1.505)  # the first sample past 1.0 + 0.5
    at = {round(t, 3): error for t, error, _ in rows}
    assert abs(at[1.5]) < 0.05 and at[1.995] < -5.0  # kept, then the wheels pull V to 0
    # back on the wheels at 3.0 s as the plain filter is (0.10 m/s high: the lock pulled
    # the bias), within 0.15 m/s of the truth
    assert 0.0 < rows[-1, 1] <= plain[-1, 1] < 0.15 and estimator.wheels_left_out == 1


def test_a_receiver_keeps_v_and_s_through_a_lock_on_ice(setup_without_abs) -> None:
    """brake-on-ice without ABS: the plain filter ends 21 m short and reads V 11.7 m/s low
    on average while braking; with the receiver V stays within 0.2 m/s (the wheels pull it
    until they cross the 0.3 m/s gate, less in the sample that crosses it) and S near the
    truth."""
    data = yaml.safe_load(scenario_file("brake-on-ice").read_text(encoding="utf-8"))
    data["gnss"] = {}
    trace = run(setup_without_abs, parse_scenario(data, "brake-on-ice"), "preview").trace
    braking = (trace["time_s"] >= 0.5) & (trace["time_s"] <= 2.0)
    speed_error = trace["speed_est_mps"] - trace["speed_mps"]
    assert np.all(trace["wheel_speed_fl_mps"][(trace["time_s"] > 0.8) & braking] < 0.5)  # locked
    assert abs(np.mean(speed_error[braking])) < 0.1
    assert np.max(np.abs(speed_error[braking])) < 0.3  # the wheels' pull before the gate
    assert abs(trace["position_est_m"][-1] - trace["position_m"][-1]) < 2 * 1.5


@pytest.mark.parametrize("gnss,message", [
    ({"rate_hz": 0.0}, "gnss: rate_hz=0.0: expected a number in [0.1, 100.0]"),
    ({"std_m": 1.0}, "gnss: unknown key(s) ['std_m']"),
    ([1.0], "gnss: expected a mapping"),
])
def test_a_scenarios_bad_receiver_is_refused_naming_the_field(gnss, message) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_endurance(5, gnss), "x")
    assert message in str(err.value)


def test_the_position_error_metrics_skip_steps_without_an_estimate(setup) -> None:
    """A graph run's trace may lack the last estimates (a recorder killed before its chunk
    was written): the position error is over the steps that have one."""
    trace = run(setup, parse_scenario(_endurance(5, None) | {"duration_s": 1.0}, "x"),
                "preview").trace
    full = compute_metrics(trace, 0)
    error = trace["position_est_m"] - trace["position_m"]
    arrays = {column: values.copy() for column, values in trace.arrays().items()}
    arrays["position_est_m"][-3:] = math.nan
    cut = compute_metrics(Trace.from_rows(dict(zip(arrays, row, strict=True))
                                          for row in zip(*arrays.values(), strict=True)), 0)
    assert full["position_error_final_m"] == error[-1]
    assert cut["position_error_final_m"] == error[-4]
    assert cut["position_error_max_m"] == np.max(np.abs(error[:-3]))
