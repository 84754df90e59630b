"""
Bags: read numeric signals and summaries from rosbag2 bags and MCAP files, and write bags.

Readable: rosbag2 folders with MCAP or sqlite3 storage, single ``.mcap`` and ``.db3``
files, and the folder of a killed recorder (its complete chunks are recovered). Bags store
integer nanoseconds; every public result is in float seconds (:mod:`sysid.timebase`),
except :class:`RawMessage`, which keeps the nanoseconds for exact replay.
"""
from sysid.bag.reading import bag_info, read_raw_messages
from sysid.bag.records import BagInfo, RawMessage, Signal, TopicInfo, USABLE_TYPES
from sysid.bag.signals import parse_topic_spec, read_signal
from sysid.bag.writing import BagWriter, write_joint_state_bag

__all__ = ['BagInfo', 'BagWriter', 'RawMessage', 'Signal', 'TopicInfo', 'USABLE_TYPES',
           'bag_info', 'parse_topic_spec', 'read_raw_messages', 'read_signal',
           'write_joint_state_bag']
