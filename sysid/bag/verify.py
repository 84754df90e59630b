"""
Check a bag in depth (``sysid info --verify``): every CRC present, every message decoded.

The normal read already skips a chunk whose CRC does not match and does not trust a summary
whose CRC does not match (and says so); this checks, per MCAP file, every CRC the file
carries: each chunk's, the data section's (it covers the records outside the chunks, such
as message indexes) and the summary's (its channels, schemas and indexes). rosbags' own
writer stores 0 ("not computed") in all of them; ``record`` and ``convert`` write real
ones. Then every message of every topic is decoded with the bag's message definitions,
counting those that do not decode.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
import struct

from mcap.exceptions import McapError
from mcap.records import Chunk, DataEnd
from mcap.stream_reader import CRCValidationError, StreamReader

from sysid.bag.mcap_indexed import chunk_crc_error, summary_crc_error
from sysid.bag.scan import scan_bag
from sysid.errors import BagError

__all__ = ['VerifyReport', 'verify_bag']


@dataclass(frozen=True)
class VerifyReport:
    """
    What :func:`verify_bag` found.

    Attributes
    ----------
    lines : tuple of str
        One line per finding, for printing.
    problems : tuple of str
        What is wrong (empty: the bag verified).

    """

    lines: tuple[str, ...]
    problems: tuple[str, ...]


@dataclass
class _FileCrcs:
    """What the CRC check of one MCAP file found."""

    chunks: int = 0
    with_crc: int = 0
    data_crc: str = 'absent'
    problems: list[str] = field(default_factory=list)


def _file_crcs(path: Path) -> _FileCrcs:
    """Check every chunk CRC (reading on after a bad one), the data-section and summary CRC."""
    found = _FileCrcs()
    try:
        with path.open('rb') as file:
            reader = StreamReader(file, emit_chunks=True, validate_crcs=True)
            for record in reader.records:
                _check_record(record, found, path)
    except CRCValidationError as err:  # the stream reader's check of DataEnd
        found.problems.append(f'{path.name}: the data section (the records outside the '
                              f'chunks: message indexes, metadata) fails its CRC ({err})')
    except (McapError, ValueError, struct.error, EOFError, MemoryError) as err:
        text = ' '.join(str(err).split()) or type(err).__name__
        found.problems.append(f'{path.name}: the record after chunk {found.chunks} is corrupt '
                              f'or cut off: {text}')
    with path.open('rb') as file:
        if problem := summary_crc_error(file):
            found.problems.append(f'{path.name}: {problem}')
    return found


def _check_record(record: object, found: _FileCrcs, path: Path) -> None:
    """Account for one top-level record in the CRC check."""
    if isinstance(record, Chunk):
        found.chunks += 1
        found.with_crc += record.uncompressed_crc != 0
        if problem := chunk_crc_error(record):
            found.problems.append(f'{path.name}: chunk {found.chunks} is corrupt: {problem}')
    elif isinstance(record, DataEnd):
        found.data_crc = 'checked' if record.data_section_crc else 'absent'


def _summary_line(path: Path) -> str:
    """Say whether a file's footer carries a summary CRC."""
    with path.open('rb') as file:
        size = file.seek(0, 2)
        file.seek(max(size - 12, 0))
        tail = file.read(4)
    return 'summary CRC checked' if len(tail) == 4 and tail != b'\0\0\0\0' else \
        'no summary CRC'


def _mcap_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path] if path.suffix == '.mcap' else []
    return sorted(path.glob('*.mcap'))


def verify_bag(path: str | Path) -> VerifyReport:
    """
    Check chunk CRCs (MCAP) and decode every message of a bag.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file.

    Returns
    -------
    VerifyReport
        Findings and problems.

    Raises
    ------
    BagError
        The bag cannot be read at all.

    """
    path = Path(path)
    lines: list[str] = []
    problems: list[str] = []
    files = _mcap_files(path)
    for file in files:
        found = _file_crcs(file)
        lines.append(f'{file.name}: {found.chunks} chunk(s), {found.with_crc} with a CRC '
                     f'(checked), {found.chunks - found.with_crc} without; data-section CRC '
                     f'{found.data_crc}; {_summary_line(file)}')
        problems += found.problems
    scan = scan_bag(path, lambda _topic: True)
    problems += [p for p in scan.problems if 'not closed cleanly' in p]
    # What the CRC check above said of each file is not said twice.
    problems += [p for p in scan.damaged if not p.startswith(tuple(f'{f.name}: ' for f in files))]
    decoded: Counter[str] = Counter()
    failed: Counter[str] = Counter()
    first_error: dict[str, str] = {}
    for message in scan.messages:
        try:
            scan.deserialize(message)
        except BagError as err:
            failed[message.topic] += 1
            first_error.setdefault(message.topic, str(err))
        else:
            decoded[message.topic] += 1
    for topic in sorted(scan.topics):
        lines.append(f'{topic}: {decoded[topic]} message(s) decoded, {failed[topic]} failed')
        if failed[topic]:
            problems.append(f'{failed[topic]} message(s) of {topic} do not decode (first: '
                            f'{first_error[topic]})')
    return VerifyReport(tuple(lines), tuple(problems))
