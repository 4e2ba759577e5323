"""``traction_msgs/GroundTruth`` <-> the plant's trace columns, one field per column.

The plant simulator publishes its ground truth at every sample on ``/sim/ground_truth``, so
that a recorded bag alone holds what :func:`traction_control.analysis.metrics.compute_metrics`
needs. The columns are :data:`~traction_control.nodes.recording.TRUTH_COLUMNS` (the trace's
columns that do not come from the vehicle stack); :data:`FIELDS` pairs each message field
with its column, and is the only place that does.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from traction_msgs.msg import GroundTruth

# (message field, trace column); units are the column's (analysis.trace.COLUMNS).
FIELDS = (
    ("time", "time_s"), ("motor_torque", "torque_actual_nm"), ("speed", "speed_mps"),
    ("position", "position_m"), ("acceleration", "accel_mps2"),
    ("omega_fl", "omega_fl_radps"), ("omega_fr", "omega_fr_radps"),
    ("omega_rl", "omega_rl_radps"), ("omega_rr", "omega_rr_radps"),
    ("wheel_speed_fl", "wheel_speed_fl_mps"), ("wheel_speed_fr", "wheel_speed_fr_mps"),
    ("slip_ratio_fl", "slip_fl"), ("slip_ratio_fr", "slip_fr"),
    ("sigma_ref_fl", "sigma_ref_fl"), ("sigma_ref_fr", "sigma_ref_fr"),
    ("mu_fl", "mu_fl"), ("mu_fr", "mu_fr"), ("fz_fl", "fz_fl_n"), ("fz_fr", "fz_fr_n"),
)


def ground_truth_msg(truth: dict[str, float], stamp: Time, sequence: int) -> GroundTruth:
    """The ground truth of one sample as a message.

    Args:
        truth: the sample's truth columns (``TraceRecorder.truth``).
        stamp: the sample instant (the stamp of the step's sensor messages).
        sequence: the publisher's sample counter.
    """
    msg = GroundTruth()
    msg.header.stamp = stamp
    msg.sequence = sequence
    for field, column in FIELDS:
        setattr(msg, field, float(truth[column]))
    return msg


def truth_columns(msg: GroundTruth) -> dict[str, float]:
    """The truth columns of a ground-truth message (exact: float64 both ways)."""
    return {column: float(getattr(msg, field)) for field, column in FIELDS}
