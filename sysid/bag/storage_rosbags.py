"""Storage reader for sqlite3 (.db3) bags and rosbag2 folders, with rosbags' AnyReader."""
from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.base import TypesysError

from sysid.bag.datatypes import Scan, TopicStats, Wanted
from sysid.bag.progress import ReadProgress
from sysid.errors import BagError
from sysid.userfiles import library_errors, regular_file

__all__ = ['scan_rosbags']


def scan_rosbags(path: Path, wanted: Wanted, storage: str) -> Scan:
    """Read a rosbag2 folder or .db3 file with rosbags' AnyReader."""
    if path.is_file() or path.suffix == '.db3':
        regular_file(path, 'bag file', BagError)  # a FIFO would block the reader
    # sqlite (apsw) raises its own errors on a damaged file (CorruptError, a cut-off file).
    with library_errors(f'bag {path}', f'reading its {storage} storage', BagError):
        return _scan(path, wanted, storage)


def _scan(path: Path, wanted: Wanted, storage: str) -> Scan:
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            scan = Scan(storage, reader.typestore)
            progress = ReadProgress(path)
            for conn, log_ns, data in reader.messages():
                scan.add(conn.topic, conn.msgtype, log_ns, data if wanted(conn.topic) else None)
                progress.add()
            progress.done()
            for conn in reader.connections:
                scan.topics.setdefault(conn.topic, TopicStats(conn.msgtype))
            return scan
    except (ReaderError, AnyReaderError, OSError, SerdeError, TypesysError) as err:
        raise BagError(f'cannot read bag {path}: {err}') from err
