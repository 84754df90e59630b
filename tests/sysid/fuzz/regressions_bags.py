"""
Regression corpus of the bag readers (issue 25): each case failed before its fix (a hang,
a traceback, or a damaged bag reported as intact) and must now give one clean line.
"""
from __future__ import annotations

import os
from pathlib import Path

from corpus import Case
import numpy as np

from sysid.bag.writing import write_joint_state_bag


def _bag(folder: Path, storage: str = 'mcap', samples: int = 300) -> Path:
    t = np.arange(samples) * 0.1
    u = np.where((np.arange(samples) // 7) % 2 == 0, 1.0, -1.0)
    y = np.convolve(u, 0.1 * 0.9 ** np.arange(60))[:samples]  # first order, pole 0.9
    y = y + 0.01 * np.random.default_rng(1).standard_normal(samples)
    return write_joint_state_bag(folder / 'bag', {'/plant/input': (t, ['u'], u),
                                                  '/plant/measurement': (t, ['y'], y)},
                                 storage)


def _metadata(make: str) -> Case:
    def write(folder: Path) -> list[str]:
        bag = _bag(folder)
        meta = bag / 'metadata.yaml'
        meta.unlink()
        if make == 'fifo':  # was a hang: the reader waited for a writer
            os.mkfifo(meta)
        elif make == 'dev_zero':  # was 16 GB read in 30 s
            meta.symlink_to('/dev/zero')
        elif make == 'deep':  # was RecursionError
            meta.write_text('rosbag2_bagfile_information: ' + '[' * 3000 + ']' * 3000)
        else:  # a NUL byte: yaml's ReaderError escaped parse_yaml
            meta.write_bytes(b'\x00')
        return ['info', str(bag)]
    expect = {'fifo': 'is a FIFO', 'dev_zero': 'is a character device',
              'deep': 'nested more than 64', 'nul': 'is not valid YAML'}[make]
    return Case(f'bag_metadata_{make}', write, expect)


def _truncated_db3(folder: Path) -> list[str]:
    """apsw.CorruptError (a traceback) at this cut of a 300-sample sqlite3 bag."""
    bag = _bag(folder, 'sqlite3')
    data = next(bag.glob('*.db3')).read_bytes()
    cut = folder / 'cut.db3'
    cut.write_bytes(data[:len(data) - 3072])
    return ['info', str(cut)]


def _renamed_in_summary(folder: Path) -> list[str]:
    """A flip renaming /plant/input in the summary's Channel record passed --verify."""
    bag = _bag(folder)
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    data[data.rindex(b'/plant/input') + 11] ^= 1
    mcap.write_bytes(bytes(data))
    return ['info', '--verify', str(bag)]


def _footer_summary_start_beyond_the_file(folder: Path) -> list[str]:
    """A flip in the footer's summary start (not covered by any CRC) passed --verify."""
    bag = _bag(folder)
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    data[len(data) - 8 - 29 + 9 + 4] ^= 0x80  # a high byte of summary_start
    mcap.write_bytes(bytes(data))
    return ['info', '--verify', str(bag)]


def _non_utf8_path(folder: Path) -> list[str]:
    """A bag folder named with byte 0xff: UnicodeEncodeError writing the params file."""
    bag = _bag(folder / os.fsdecode(b'b\xffg'))
    return ['fit', str(bag), '--out', str(folder / 'model.yaml')]


CASES = [
    *[_metadata(make) for make in ('fifo', 'dev_zero', 'deep', 'nul')],
    Case('bag_truncated_db3', _truncated_db3, 'CorruptError'),
    Case('bag_renamed_in_summary', _renamed_in_summary, 'the summary fails its CRC'),
    Case('bag_footer_summary_start_beyond_the_file', _footer_summary_start_beyond_the_file,
         'the footer is corrupt: its summary start'),
    Case('bag_non_utf8_path_with_out', _non_utf8_path),
]
