"""QoS profiles of the graph's topics.

* sensor streams (wheel speeds, IMU, powertrain state): the ROS sensor-data profile,
  best effort, keep last 5 - a late sample is worth less than the next one. In lockstep
  the plant waits for every step's command, so a lost sample would stall a step until the
  plant's timeout: lockstep therefore makes them reliable (``reliable_sensors``).
* the control chain (state, preview, prediction, driver request, command, debug),
  volatile: in realtime best effort, keep last 1 (a stale estimate is never worth
  processing, a queue would only add latency, and a repaired sample would come too late
  for its tick; measured against reliable, see the README); in lockstep reliable, keep
  last 10 (nothing may be dropped).
* ``/friction/estimate`` (to the V2X bridge, which uploads every estimate): reliable, keep
  last 10 in both modes.
* maps (``/friction/map``, ``/v2x/friction_map``): reliable, transient local, depth 1
  (latched: a node that starts late still gets the current map).
* ``/diagnostics``: reliable, keep last 50.
* ``/clock``: best effort, depth 1, the profile rclpy's time source subscribes with.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

SENSOR = qos_profile_sensor_data
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
CONTROL_LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
RECORDED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
"""Streams that exist for the recorder (the plant's ground truth): a deep history, so that
a recorder that falls behind for a while catches up without losing a sample. (With the
control chain's depth of 10, a reliable writer drops what the recorder has not yet
acknowledged once it is 10 samples behind: seen once, 300 of 440 ground-truth samples
recorded in a lockstep demo while the test suite loaded both CPUs.)"""
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)


def sensor_profile(lockstep: bool) -> QoSProfile:
    """The profile of the sensor streams: sensor data, or reliable in lockstep.

    Args:
        lockstep: True in lockstep, where every sample must arrive.
    """
    return CONTROL if lockstep else SENSOR


def control_profile(lockstep: bool) -> QoSProfile:
    """The profile of the control chain: reliable, keep last 10 in lockstep; best effort,
    keep last 1 in realtime."""
    return CONTROL if lockstep else CONTROL_LATEST
