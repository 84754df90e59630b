"""The QoS of the data topics (plant signals, estimates, recorded and replayed topics)."""
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['DATA_QOS']

# Reliable and keep-all: estimators and the recorder must see every sample. With keep-last,
# a plant or a replay running faster than real time overwrites samples a slow subscriber
# has not taken yet; keep-all makes the publisher hold them until they are acknowledged.
# A reliable reader also matches best-effort publishers of other nodes.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)
