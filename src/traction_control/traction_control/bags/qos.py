"""QoS profiles between rclpy and bags: what a topic was offered, and what replay offers.

rclpy's policy enums and rosbags' share the rmw numbering (reliable = 1, best effort = 2,
transient local = 1, volatile = 2, keep last = 1, ...), so values are converted by number.
"""

from __future__ import annotations

from typing import Sequence

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

RECORD_DEPTH = 1000   # [messages] recorder queue per topic: it never drops while it keeps up
REPLAY_DEPTH = 100    # [messages] replay publisher history (reliable)
_NS_PER_S = 1_000_000_000


def _time(duration: Duration) -> QosTime:
    ns = max(int(duration.nanoseconds), 0)
    return QosTime(ns // _NS_PER_S, ns % _NS_PER_S)


def offered_qos(profile: QoSProfile) -> Qos:
    """A publisher's profile (from graph discovery) as the bag records it."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _time(profile.deadline), _time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def recording_qos(offered: Sequence[QoSProfile]) -> QoSProfile:
    """The subscription that matches every publisher of a topic and keeps what it gets.

    Reliable only when every publisher is reliable, transient local only when every one is
    (a latched map then arrives even though it was published before the recorder started).
    """
    reliable = bool(offered) and all(p.reliability == ReliabilityPolicy.RELIABLE
                                     for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def replay_qos(recorded: Sequence[Qos]) -> QoSProfile:
    """What replay offers on a topic: reliable (it serves best-effort and reliable
    subscriptions alike), transient local where the recording was (then with the recorded
    depth), else depth >= 100."""
    latched = bool(recorded) and all(q.durability == QosDurability.TRANSIENT_LOCAL
                                     for q in recorded)
    depth = max([1 if latched else REPLAY_DEPTH] + [int(q.depth) for q in recorded])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)
