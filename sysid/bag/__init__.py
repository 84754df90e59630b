"""
Bags: read numeric signals and summaries from rosbag2 bags and MCAP files, and write bags.

Readable: rosbag2 folders with MCAP or sqlite3 storage, single ``.mcap`` and ``.db3``
files, and the folder of a killed recorder (its complete chunks are recovered). Bags store
integer nanoseconds; every public result is in float seconds (:mod:`sysid.timebase`),
except :class:`RawMessage`, which keeps the nanoseconds for exact replay.
"""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.bag.datatypes import BagInfo, RawMessage, Signal, TopicInfo, USABLE_TYPES
    from sysid.bag.reading import bag_info, read_raw_messages
    from sysid.bag.signals import parse_topic_spec, read_signal
    from sysid.bag.streams import read_stamped_streams, StampedStream, StreamRequest
    from sysid.bag.writing import BagWriter, write_joint_state_bag

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'bag_info': 'sysid.bag.reading',
    'BagInfo': 'sysid.bag.datatypes',
    'BagWriter': 'sysid.bag.writing',
    'parse_topic_spec': 'sysid.bag.signals',
    'RawMessage': 'sysid.bag.datatypes',
    'read_raw_messages': 'sysid.bag.reading',
    'read_signal': 'sysid.bag.signals',
    'read_stamped_streams': 'sysid.bag.streams',
    'StampedStream': 'sysid.bag.streams',
    'StreamRequest': 'sysid.bag.streams',
    'Signal': 'sysid.bag.datatypes',
    'TopicInfo': 'sysid.bag.datatypes',
    'USABLE_TYPES': 'sysid.bag.datatypes',
    'write_joint_state_bag': 'sysid.bag.writing',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'BagInfo',
    'BagWriter',
    'RawMessage',
    'Signal',
    'StampedStream',
    'StreamRequest',
    'TopicInfo',
    'USABLE_TYPES',
    'bag_info',
    'parse_topic_spec',
    'read_raw_messages',
    'read_signal',
    'read_stamped_streams',
    'write_joint_state_bag',
]
