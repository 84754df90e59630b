"""
Check a bag in depth (``sysid info --verify``): chunk CRCs where present, every message decoded.

The normal read already stops at a chunk whose CRC does not match (and reports what it
recovered); this adds, per MCAP file, how many chunks carry a CRC at all (rosbags' own
writer stores 0, "not computed"; ``record`` writes real ones), and decodes every message
of every topic with the bag's message definitions, counting those that do not decode.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
import struct

from mcap.exceptions import McapError
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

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


def _chunk_crcs(path: Path) -> tuple[int, int, str | None]:
    """Return (chunks, chunks with a CRC, error) of one MCAP file; CRCs are validated."""
    chunks = with_crc = 0
    try:
        with path.open('rb') as file:
            for record in StreamReader(file, emit_chunks=True, validate_crcs=True).records:
                if isinstance(record, Chunk):
                    chunks += 1
                    with_crc += record.uncompressed_crc != 0
    except (McapError, ValueError, struct.error, EOFError) as err:
        return chunks, with_crc, ' '.join(str(err).split()) or type(err).__name__
    return chunks, with_crc, None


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
    for file in _mcap_files(path):
        chunks, with_crc, error = _chunk_crcs(file)
        lines.append(f'{file.name}: {chunks} chunk(s), {with_crc} with a CRC (checked), '
                     f'{chunks - with_crc} without')
        if error:
            problems.append(f'{file.name}: chunk {chunks + 1} is corrupt or cut off: {error}')
    scan = scan_bag(path, lambda _topic: True)
    problems += [p for p in scan.problems if 'not closed cleanly' in p]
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
