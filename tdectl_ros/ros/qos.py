"""The QoS of the wire contract (:data:`tdectl_ros.wire.QOS`) as rclpy profiles."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tdectl_ros import wire

__all__ = ['profile']


def profile(name: str) -> QoSProfile:
    """Return the ``QoSProfile`` of the contract's endpoint ``name`` (a key of ``wire.QOS``)."""
    q = wire.QOS[name]
    return QoSProfile(
        depth=q.depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if q.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if q.transient_local
                    else DurabilityPolicy.VOLATILE))
