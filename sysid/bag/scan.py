"""
One pass over a bag, whatever its storage: which reader reads which path.

Storage readers are picked from tables, like rosbags' storage plugins: a single file by
its extension, a rosbag2 folder by the ``storage_identifier`` of its metadata.yaml. A
folder without metadata.yaml (a recorder killed before writing it) is read from its
storage files directly, with a problem saying so.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from sysid.bag.records import Scan, Wanted
from sysid.bag.storage_mcap import scan_mcap_files
from sysid.bag.storage_rosbags import scan_rosbags
from sysid.errors import BagError

__all__ = ['FILE_READERS', 'not_a_bag', 'scan_bag']

#: Readers of a single storage file, by extension.
FILE_READERS: dict[str, Callable[[Path, Wanted], Scan]] = {
    '.mcap': lambda path, wanted: scan_mcap_files([path], wanted),
    '.db3': lambda path, wanted: scan_rosbags(path, wanted, 'sqlite3'),
}

def scan_bag(path: Path, wanted: Wanted) -> Scan:
    """Read every message's log time, keeping the data of topics for which wanted is True."""
    if not path.exists():
        raise BagError(f'bag {path} does not exist; give a rosbag2 folder or an .mcap file')
    if path.is_file():
        if path.suffix not in FILE_READERS:
            raise BagError(not_a_bag(path))
        return FILE_READERS[path.suffix](path, wanted)
    if (path / 'metadata.yaml').exists():
        return _scan_rosbag2_folder(path, wanted)
    mcaps = sorted(path.glob('*.mcap'))
    if mcaps:
        scan = scan_mcap_files(mcaps, wanted)
        scan.problems.insert(0, f'{path} has no metadata.yaml (ros2 bag needs one; '
                                f'`ros2 bag reindex {path}` rebuilds it); read the MCAP '
                                'file directly')
        return scan
    db3s = sorted(path.glob('*.db3'))
    if len(db3s) == 1:
        scan = scan_rosbags(db3s[0], wanted, 'sqlite3')
        scan.problems.insert(0, f'{path} has no metadata.yaml; read {db3s[0].name} directly')
        return scan
    raise BagError(not_a_bag(path))


def not_a_bag(path: Path) -> str:
    """Say what a bag is, for a path that is not one."""
    return (f'{path} is not a bag: give a rosbag2 folder (metadata.yaml with .mcap or '
            '.db3 storage), a single .mcap file or a .db3 file')


def _scan_rosbag2_folder(path: Path, wanted: Wanted) -> Scan:
    """Read a folder with metadata.yaml: MCAP files record by record, sqlite3 with rosbags."""
    meta = _read_metadata(path)
    files = [path / Path(str(name)).name for name in meta.get('relative_file_paths') or []]
    if meta['storage_identifier'] == 'mcap' and files and all(f.suffix == '.mcap' for f in files):
        # rosbags' DirectoryReader matches the QoS of metadata.yaml against the QoS in the
        # MCAP channels and yields nothing when they differ (it does for rosbag2's own
        # talker bag), and it refuses files without a summary; the mcap stream reader
        # has neither problem.
        if missing := [f.name for f in files if not f.exists()]:
            raise BagError(f'bag {path} lacks its storage file(s) {", ".join(missing)}')
        scan = scan_mcap_files(files, wanted)
    else:
        scan = scan_rosbags(path, wanted, str(meta['storage_identifier']))
    counted = sum(stats.count for stats in scan.topics.values())
    expected = meta.get('message_count')
    if scan.complete and isinstance(expected, int) and expected != counted:
        scan.problems.append(f'metadata.yaml says {expected} messages but {counted} were read')
    return scan


def _read_metadata(path: Path) -> dict[str, Any]:
    """Return rosbag2_bagfile_information of a bag's metadata.yaml; BagError if unreadable."""
    meta = path / 'metadata.yaml'
    try:
        info = YAML(typ='safe').load(meta.read_text())['rosbag2_bagfile_information']
        storage = str(info['storage_identifier'])
    except (OSError, YAMLError, KeyError, TypeError, UnicodeDecodeError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else ''
        raise BagError(f'the metadata of bag {path} is unreadable or corrupt ({meta}: '
                       f'{type(err).__name__} {reason}); restore it, or delete it to read '
                       'the MCAP file alone') from err
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'bag {path} uses storage {storage!r}; sysid reads mcap and sqlite3')
    return dict(info)
