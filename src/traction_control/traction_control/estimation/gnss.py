"""GNSS aiding of the dead-reckoned position S: map matching and an error-state filter.

The speed filter (:mod:`~traction_control.estimation.speed`) integrates V into S; with
nothing absolute its error grows with the distance driven. A GNSS fix, matched to the
road (:class:`~traction_control.estimation.road_frame.RoadFrame`), measures S directly.
:class:`PositionAiding` estimates the dead reckoning's error d (S = S_dr + d) with a
Kalman filter of its own, so the speed filter is left exactly as it is. A receiver's error
is not white: it wanders over tens of seconds (atmosphere, multipath), and a filter that
took each fix as independent would follow it. So the fix's along-road error g is a state
too, a first-order Gauss-Markov process of the fix's variance r and correlation time tau.

Dead reckoning's error has two parts. The wheels' speed scale is known only to its
variance P_ee (:mod:`~traction_control.estimation.wheel_scale`: the prior without GNSS
speeds, small once they calibrate it); its residual e makes d grow as e dS, the same e
metre after metre, so d's variance grows with the square of the distance, not with the
distance. e is a "consider" state (Schmidt-Kalman): its variance comes from the wheels'
scale, fixes do not estimate it, but its covariance with d and g is carried, so a fix is
weighted by how much the wheels could have drifted since it was last corrected. The rest
(noise, slip, grade) is a random walk of q per metre:

    predict:  d <- d,  P_dd <- P_dd + 2 P_de dS + P_ee dS^2 + q |dS|,  P_de <- P_de + P_ee dS,
              P_ge <- P_ge                                  (dS: S_dr driven in the sample)
              at a fix, dt after the last one:  a = exp(-dt / tau),
              g <- a g,  P_gg <- a^2 P_gg + (1 - a^2) r,  P_dg <- a P_dg,  P_ge <- a P_ge
    update:   z = S_fix - S_dr(t_fix) = d + g,  H = [1, 1, 0],  K_e = 0

When GNSS speeds shrink P_ee, the carried covariances are held within what the variances
allow (|P_de| <= sqrt(P_dd P_ee), the same for P_ge). With tau = 0 and P_ee = 0 this is
the plain one-state filter of a random walk with R = r.

A fix is valid at its stamp t_fix but reaches the estimator later (the receiver's
latency). The dead-reckoned S at t_fix comes from a short history, so the latency costs
nothing. A fix is applied with the first sample at or after ``t_fix + apply_delay_s``
(a late fix with the next sample after it arrives): in lockstep this fixes the sample it
acts on whatever order the messages come in, and the ROS graph gives the in-process
loop's numbers.

A fix whose innovation exceeds ``gate_sigma`` standard deviations is refused as an
outlier (multipath), unless ``reset_after_refused`` fixes in a row were refused: then the
dead reckoning is what is wrong (locked wheels carry S with them) and the filter restarts
on the fix.
"""

from __future__ import annotations

import collections
import dataclasses
import math

from traction_control.estimation.recent import DueQueue, Recent
from traction_control.estimation.road_frame import RoadFrame
from traction_control.params import bounded, register

_FLOOR_M2 = 1e-8
"""White part of a fix's error [m^2] (0.1 mm): keeps the update defined for a perfect fix."""


@dataclasses.dataclass(frozen=True)
class GnssReading:
    """What a receiver reports (``sensor_msgs/NavSatFix`` in the graph).

    Attributes:
        time_s: time the fix is valid at [s].
        latitude_deg, longitude_deg: WGS84 position [deg].
        var_east_m2, var_north_m2: variances of the east and north errors [m^2], NaN when
            the receiver gives none.
        has_fix: false when the receiver has no fix (the position means nothing).
        cov_east_north_m2: covariance of the east and north errors [m^2].
    """

    time_s: float
    latitude_deg: float
    longitude_deg: float
    var_east_m2: float
    var_north_m2: float
    has_fix: bool = True
    cov_east_north_m2: float = 0.0


@dataclasses.dataclass(frozen=True)
class GnssFix:
    """One reading matched to the road.

    Attributes:
        time_s: time the fix is valid at [s].
        position_m: distance along the road [m].
        lateral_m: offset to the left of the road's line [m].
        position_var_m2: variance of ``position_m`` [m^2], or NaN when the receiver gives none.
        has_fix: the receiver's flag.
    """

    time_s: float
    position_m: float
    lateral_m: float
    position_var_m2: float
    has_fix: bool = True


def variance_problem(name: str, value: float) -> str | None:
    """Why ``value`` is not a variance (NaN, unknown, is one), naming ``name``; or None."""
    if math.isnan(value) or 0.0 <= value < math.inf:
        return None
    return f"{name}={value!r}: expected a value in [0, inf) or NaN"


def gauss_markov_decay(dt_s: float, correlation_s: float) -> float:
    """exp(-dt / tau) of a first-order Gauss-Markov process over ``dt_s`` [s] (0 when
    ``correlation_s`` is 0: white)."""
    return math.exp(-dt_s / correlation_s) if correlation_s > 0.0 else 0.0


def match_to_road(reading: GnssReading, road: RoadFrame, near_m: float | None = None,
                  within_m: float = math.inf) -> GnssFix:
    """The reading as a position along ``road``, on the stretch within ``within_m`` of S =
    ``near_m`` when given (:meth:`RoadFrame.to_road`); non-finite numbers stay non-finite,
    and :meth:`PositionAiding.offer` refuses them."""
    position, lateral = road.to_road(reading.latitude_deg, reading.longitude_deg, near_m,
                                     within_m)
    at = position if math.isfinite(position) else 0.0
    return GnssFix(reading.time_s, position, lateral,
                   road.along_variance_m2(reading.var_east_m2, reading.var_north_m2,
                                          reading.cov_east_north_m2, at),
                   reading.has_fix)


@register
@dataclasses.dataclass(frozen=True)
class GnssAidingSettings:
    """How the estimator uses GNSS fixes (config/estimator.yaml: gnss)."""

    apply_delay_s: float = bounded(0.0, 2.0, "a fix acts at its stamp plus this [s]")
    default_std_m: float = bounded(0.01, 100.0, "along-road std of a fix without covariance [m]")
    drift_var_m2_per_m: float = bounded(0.0, 1.0, "growth of the dead reckoning's error "
                                        "variance per metre driven, beyond the wheels' "
                                        "scale [m^2/m]")
    initial_std_m: float = bounded(0.0, 1000.0, "std of S at the first sample [m]")
    error_correlation_s: float = bounded(0.0, 3600.0, "correlation time of the receiver's "
                                         "error [s] (0: white)")
    gate_sigma: float = bounded(1.0, 100.0, "innovation gate [standard deviations]")
    reset_after_refused: int = bounded(1, 1000, "refused fixes in a row that restart the filter")
    max_lateral_m: float = bounded(0.0, 1000.0, "fixes farther from the road are refused [m]")
    match_window_m: float = bounded(1.0, 1e6, "a fix is matched among the pieces of road "
                                    "that reach within this of the estimate of S (plus "
                                    "gate_sigma of its std) [m]")
    history_s: float = bounded(0.1, 60.0, "dead-reckoned S kept for late fixes [s]")
    default_speed_std_mps: float = bounded(0.001, 10.0, "std of a GNSS speed without "
                                           "covariance [m/s]")
    wheel_gate_mps: float = bounded(0.0, 100.0, "wheels this far from a GNSS speed are left "
                                    "out [m/s]")
    wheel_agreements_to_trust: int = bounded(1, 100, "GNSS speeds in a row that must agree "
                                             "with left-out wheels to take them back")
    speed_timeout_s: float = bounded(0.0, 60.0, "with no GNSS speed for this long the wheels "
                                     "are trusted again [s]")
    wheel_scale_initial_std: float = bounded(0.0, 0.1, "std of the rear wheels' speed scale "
                                             "before the first GNSS speed [-]")
    wheel_scale_walk_per_sqrt_s: float = bounded(0.0, 0.01, "random walk of that scale "
                                                 "[1/sqrt(s)]")
    wheel_scale_min_speed_mps: float = bounded(0.1, 100.0, "slower GNSS speeds do not "
                                               "calibrate it [m/s]")
    wheel_scale_max_accel_mps2: float = bounded(0.0, 100.0, "nor do those with the car "
                                                "accelerating or braking harder [m/s^2]")


class PositionAiding:
    """The dead reckoning's error d [m] and the fixes' error g [m], from GNSS fixes.

    Args:
        settings: the filter's settings.
    """

    def __init__(self, settings: GnssAidingSettings) -> None:
        self.settings = settings
        self.offset_m = 0.0        # d
        self.fix_error_m = 0.0     # g
        self.variance_m2 = settings.initial_std_m ** 2  # P_dd
        self._p_dg, self._p_gg = 0.0, 0.0
        self._p_de, self._p_ge = 0.0, 0.0  # with the wheels' scale residual e [m]
        self._last_p_ee = math.inf
        self._drift = settings.drift_var_m2_per_m
        self._last_fix_s: float | None = None
        self._history = Recent(settings.history_s)  # S_dr by time
        self._queue: DueQueue[GnssFix] = DueQueue(settings.apply_delay_s)
        self.applied = 0
        self.refused: collections.Counter[str] = collections.Counter()
        self.resets = 0
        self._refused_in_row = 0

    @property
    def std_m(self) -> float:
        """Standard deviation of d, and so of S [m]."""
        return math.sqrt(max(self.variance_m2, 0.0))

    def offer(self, fix: GnssFix) -> str | None:
        """Queue a fix; returns why it is refused at once (non-finite, a negative variance,
        off the road), else None. Refusals are counted by kind in ``refused``."""
        problem = self._invalid(fix)
        if problem is not None:
            kind, reason = problem
            self.refused[kind] += 1
            return reason
        self._queue.put(fix)
        return None

    def _invalid(self, fix: GnssFix) -> tuple[str, str] | None:
        if not fix.has_fix:
            return "no fix", "the receiver reports no fix"
        if not all(map(math.isfinite, (fix.time_s, fix.position_m, fix.lateral_m))):
            return "non-finite", "time_s, position_m and lateral_m must be finite"
        problem = variance_problem("position_var_m2", fix.position_var_m2)
        if problem is not None:
            return "variance", problem
        limit = self.settings.max_lateral_m
        if abs(fix.lateral_m) > limit:
            return "off the road", f"lateral_m={fix.lateral_m:.1f}: expected within +-{limit} m"
        return None

    def step(self, time_s: float, dead_reckoned_m: float, driven_m: float,
             scale_variance: float) -> None:
        """One sample: the drift over ``driven_m`` [m] driven since the last one (the
        wheels' scale of variance ``scale_variance`` [-] and the random walk), the history,
        and every due fix."""
        p_ee = scale_variance
        self.variance_m2 += (2.0 * self._p_de + p_ee * driven_m) * driven_m \
            + self._drift * abs(driven_m)
        self._p_de += p_ee * driven_m
        if p_ee < self._last_p_ee:
            # GNSS speeds calibrated the scale: keep the carried covariances within what
            # the variances allow now
            bound, bound_g = math.sqrt(self.variance_m2 * p_ee), math.sqrt(self._p_gg * p_ee)
            self._p_de = min(max(self._p_de, -bound), bound)
            self._p_ge = min(max(self._p_ge, -bound_g), bound_g)
        self._last_p_ee = p_ee
        self._history.add(time_s, dead_reckoned_m)
        for fix in self._queue.due(time_s):
            self._update(fix)

    def _update(self, fix: GnssFix) -> None:
        s = self.settings
        then = self._history.at(fix.time_s)
        if then is None:
            self.refused["older than the history"] += 1
            return
        at_fix = then[0]
        r = s.default_std_m ** 2 if math.isnan(fix.position_var_m2) else fix.position_var_m2
        # the fix error's Gauss-Markov step from the last fix (none yet: its stationary law)
        a = (0.0 if self._last_fix_s is None else
             gauss_markov_decay(max(fix.time_s - self._last_fix_s, 0.0), s.error_correlation_s))
        g, p_dg, p_gg = a * self.fix_error_m, a * self._p_dg, a * a * self._p_gg + (1 - a * a) * r
        p_ge = a * self._p_ge
        p_dd = self.variance_m2
        innovation = fix.position_m - at_fix - self.offset_m - g
        spread = p_dd + 2.0 * p_dg + p_gg + _FLOOR_M2
        self._last_fix_s = fix.time_s
        if innovation * innovation > s.gate_sigma ** 2 * spread:
            self._refused_in_row += 1
            # the refused fix still ages the error state: the next one is dt from it
            self.fix_error_m, self._p_dg, self._p_gg, self._p_ge = g, p_dg, p_gg, p_ge
            if self._refused_in_row < s.reset_after_refused:
                self.refused["outside the gate"] += 1
                return
            # restart on the fix: d + g = z, each with the fix's variance
            self.offset_m, self.fix_error_m = fix.position_m - at_fix, 0.0
            self.variance_m2, self._p_dg, self._p_gg = r, -r if a > 0.0 else 0.0, r
            self._p_de = self._p_ge = 0.0
            self.resets += 1
            self._refused_in_row = 0
            return
        self._refused_in_row = 0
        k_d, k_g = (p_dd + p_dg) / spread, (p_dg + p_gg) / spread
        self.offset_m += k_d * innovation
        self.fix_error_m = g + k_g * innovation
        # P <- P - K H P with H P = [p_dd + p_dg, p_dg + p_gg, p_de + p_ge] (e: K_e = 0)
        h_d, h_g, h_e = p_dd + p_dg, p_dg + p_gg, self._p_de + p_ge
        self.variance_m2 = p_dd - k_d * h_d
        self._p_dg = p_dg - k_d * h_g
        self._p_gg = p_gg - k_g * h_g
        self._p_de -= k_d * h_e
        self._p_ge = p_ge - k_g * h_e
        self.applied += 1
