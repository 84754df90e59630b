"""
One pass over a bag, whatever its storage: which reader reads which path.

Storage readers are picked from tables, like rosbags' storage plugins: a single file by
its extension, a rosbag2 folder by the ``storage_identifier`` of its metadata.yaml. A
folder without metadata.yaml (a recorder killed before writing it) is read from its
storage files directly, with a problem saying so.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Callable

from sysid.bag.datatypes import Scan, Wanted
from sysid.bag.storage_mcap import scan_mcap_files
from sysid.bag.storage_rosbags import scan_rosbags
from sysid.errors import BagError
from sysid.userfiles import load_yaml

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
    names, twice = _storage_names(path, meta)
    files = [path / name for name in names]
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
    for problem in twice:
        scan.damage(problem)
    _compare_count(scan, meta.get('message_count'))
    return scan


def _storage_names(path: Path, meta: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Return the storage file names of metadata.yaml, each once, and what was named twice."""
    names = meta.get('relative_file_paths') or []
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise BagError(f'the metadata of bag {path} is corrupt: relative_file_paths must be a '
                       f'list of file names; got {_short(names)}; restore it, or delete '
                       'metadata.yaml to read the MCAP file alone')
    # A name is a file of the folder (a path elsewhere is not followed).
    counts = Counter(Path(name).name for name in names)
    twice = [f'metadata.yaml names {name} {count} times in relative_file_paths; it is read '
             'once' for name, count in counts.items() if count > 1]
    return list(counts), twice


def _compare_count(scan: Scan, expected: Any) -> None:
    """Say when the messages read differ from metadata.yaml's message_count."""
    counted = sum(stats.count for stats in scan.topics.values())
    if not isinstance(expected, int) or isinstance(expected, bool) or expected == counted:
        return
    if not scan.complete and expected > counted:
        scan.damage(f'{counted} of the {expected} messages metadata.yaml lists were read; '
                    f'{expected - counted} are lost')
    elif not scan.damaged:
        scan.problems.append(f'metadata.yaml says {expected} messages but {counted} were read')


def _read_metadata(path: Path) -> dict[str, Any]:
    """Return rosbag2_bagfile_information of a bag's metadata.yaml; BagError if unreadable."""
    meta = path / 'metadata.yaml'
    try:
        document = load_yaml(meta, 'file', BagError)
    except BagError as err:
        raise BagError(f'the metadata of bag {path} is unreadable or corrupt ({err}); restore '
                       'it, or delete it to read the MCAP file alone') from err
    info = document.get('rosbag2_bagfile_information') if isinstance(document, dict) else None
    if not isinstance(info, dict) or 'storage_identifier' not in info:
        raise BagError(f'the metadata of bag {path} is unreadable or corrupt ({meta} has no '
                       'rosbag2_bagfile_information.storage_identifier); restore it, or delete '
                       'it to read the MCAP file alone')
    storage = info['storage_identifier']
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'bag {path} uses storage {_short(storage)}; sysid reads mcap and sqlite3')
    return dict(info)


def _short(value: Any) -> str:
    """Show a value of a corrupt metadata.yaml in at most 80 characters."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + '...'
