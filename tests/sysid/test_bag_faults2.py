"""
Bags, second fault round (issue 25): section CRCs written and checked, damaged chunks
skipped and counted (the intact ones after them kept), truncated bags and files named twice
reported, metadata.yaml under the reader contract, duplicate stamps dropped and counted.
"""
from __future__ import annotations

from pathlib import Path
import shutil
import struct
import zlib

from bag_faults import chunk_offsets, chunked_bag, flip_bit, flip_in_chunk
from mcap.stream_reader import StreamReader
import numpy as np
import pytest

from sysid.bag.reading import bag_info, read_raw_messages
from sysid.bag.signals import read_signal
from sysid.bag.writing import write_joint_state_bag
from sysid.cli import main
from sysid.errors import BagError

FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
MAGIC_SIZE = 8


@pytest.fixture(scope='module')
def clean_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return chunked_bag(tmp_path_factory.mktemp('bags') / 'b13')


def _copy(bag: Path, target: Path) -> tuple[Path, Path]:
    shutil.copytree(bag, target)
    return target, next(target.glob('*.mcap'))


def _footer(mcap: Path) -> tuple[int, int, int, bytes]:
    """(summary_start, summary_offset_start, summary_crc, file bytes) of an MCAP file."""
    data = mcap.read_bytes()
    footer = len(data) - MAGIC_SIZE - FOOTER_SIZE
    assert data[footer] == 0x02
    start, offset_start, crc = struct.unpack_from('<QQI', data, footer + 9)
    return start, offset_start, crc, data


def test_written_bags_carry_the_data_and_summary_crcs(tmp_path: Path) -> None:
    """Issue 25 item 9: both were 0 ("not computed") in bags of record and convert."""
    bag = write_joint_state_bag(tmp_path / 'bag', {
        '/plant/input': (np.arange(50) * 0.1, ['u'], np.ones(50))})
    mcap = next(bag.glob('*.mcap'))
    summary_start, _, summary_crc, data = _footer(mcap)
    footer = len(data) - MAGIC_SIZE - FOOTER_SIZE
    # MCAP: the summary CRC covers the summary section and the footer up to its crc field.
    assert summary_crc != 0
    assert summary_crc == zlib.crc32(data[summary_start:footer + 1 + 8 + 16])
    data_end = summary_start - (1 + 8 + 4)
    assert data[data_end] == 0x0F
    (data_crc,) = struct.unpack_from('<I', data, data_end + 9)
    assert data_crc != 0 and data_crc == zlib.crc32(data[:data_end])
    with mcap.open('rb') as file:  # the mcap package's own check of the data section
        assert list(StreamReader(file, validate_crcs=True).records)


def test_verify_catches_a_topic_renamed_in_the_summary(clean_bag: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25 item 9: a flip that renamed /plant/input in the summary passed --verify."""
    bag, mcap = _copy(clean_bag, tmp_path / 'renamed')
    data = mcap.read_bytes()
    flip_bit(mcap, data.rindex(b'/plant/input') + 11, 0)  # the summary's Channel record
    assert main(['info', '--verify', str(bag)]) == 1
    captured = capsys.readouterr()
    assert captured.err.count('sysid: error:') == 1 and 'summary' in captured.err
    # The plain read does not trust the damaged summary: it reads the chunks' own records.
    assert main(['info', str(bag)]) == 0
    out = capsys.readouterr().out
    assert '/plant/input ' in out and '/plant/inpuu' not in out
    assert 'closed cleanly: yes\n' not in out and 'summary' in out
    assert bag_info(bag).message_count == 6000


def test_verify_catches_a_flip_outside_the_chunks(clean_bag: Path, tmp_path: Path) -> None:
    """The data-section CRC covers the message indexes, which no chunk CRC covers."""
    bag, mcap = _copy(clean_bag, tmp_path / 'index')
    start, length = chunk_offsets(mcap)[3]
    flip_bit(mcap, start + length + 20, 0)  # inside chunk 4's message index records
    assert main(['info', '--verify', str(bag)]) == 1


def test_a_damaged_chunk_is_skipped_and_the_later_ones_are_read(
        clean_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25 item 5: a flip in chunk 2 of 13 left 262 of 6000 messages, silently."""
    bag, mcap = _copy(clean_bag, tmp_path / 'flipped')
    flip_in_chunk(mcap, 2)
    info = bag_info(bag)
    assert info.damaged and info.message_count == 6000 - 462
    assert any('chunk 2 of 13' in line and '462 messages' in line for line in info.damaged)
    assert main(['info', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'closed cleanly: yes\n' not in out and 'DAMAGED' in out and 'chunk 2 of 13' in out
    u = read_signal(bag, 'plant/input')
    assert u.t.size == 3000 - 231 and u.t[-1] == pytest.approx(300.9)
    assert any('chunk 2 of 13' in p for p in u.problems)
    messages, _ = read_raw_messages(bag)
    assert len(messages) == 6000 - 462


def test_a_damaged_chunk_without_summary_is_skipped_too(clean_bag: Path,
                                                        tmp_path: Path) -> None:
    """The stream reader (a killed recorder's file) also reads on after a bad chunk."""
    bag, mcap = _copy(clean_bag, tmp_path / 'cut')
    flip_in_chunk(mcap, 2)
    end = chunk_offsets(mcap)[-1][0]
    mcap.write_bytes(mcap.read_bytes()[:end + 10])  # the last chunk and the summary cut off
    info = bag_info(bag)
    assert not info.complete and info.damaged
    assert info.message_count == 6000 - 462 - 456  # chunks 2 (462 messages) and 13 (456) lost
    assert any('chunk 2' in line for line in info.damaged)


def test_a_truncated_bag_is_reported_with_what_it_lost(clean_bag: Path, tmp_path: Path) -> None:
    bag, mcap = _copy(clean_bag, tmp_path / 'truncated')
    mcap.write_bytes(mcap.read_bytes()[:len(mcap.read_bytes()) * 2 // 3])
    info = bag_info(bag)
    assert not info.complete and info.damaged
    assert any('of the 6000 messages metadata.yaml lists' in line for line in info.damaged)


def test_a_file_named_twice_in_the_metadata_is_read_once(
        clean_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25 item 5: relative_file_paths naming a file twice played every message twice."""
    bag, _ = _copy(clean_bag, tmp_path / 'twice')
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('  - twice.mcap\n', '  - twice.mcap\n' * 2)
                    if '  - twice.mcap' in meta.read_text() else
                    meta.read_text().replace('  - b13.mcap\n', '  - b13.mcap\n' * 2))
    info = bag_info(bag)
    assert info.message_count == 6000
    assert any('names b13.mcap 2 times' in line for line in info.damaged)
    messages, _ = read_raw_messages(bag)
    assert len(messages) == 6000
    assert main(['info', str(bag)]) == 0
    assert 'closed cleanly: yes\n' not in capsys.readouterr().out


def test_one_bad_chunk_of_one_names_the_crc(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    bag, mcap = _copy(chunked_bag(tmp_path / 'one', samples=100, chunks=1), tmp_path / 'copy')
    flip_in_chunk(mcap, 1)
    with pytest.raises(BagError, match='crc validation failed'):
        read_signal(bag, 'plant/input')


# ------------------------------------------------------------ duplicate stamps (item 3)

def _fopdt_bag(path: Path, duplicated: float) -> Path:
    """The FOPDT bag of test_cli_fit (T 5, K 2, tau 3, PRBS), a fraction of y stamps doubled."""
    from sysid.models.fopdt import first_order_plus_dead_time
    from sysid.sim.excitation import make_excitation
    from sysid.sim.plant import simulate
    u = make_excitation('prbs', dt=0.1, period=1.5, seed=1).signal(3000)
    model = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)
    clean = simulate(model, u, [[0.0]], [[0.0]]).y
    y = simulate(model, u, [[0.0]], [[float(np.var(clean)) / 100.0]], seed=1).y.reshape(-1)
    t = np.arange(3000) * 0.1
    rng = np.random.default_rng(5)
    twice = np.sort(rng.choice(3000, round(duplicated * 3000), replace=False))
    # The second message of a stamp carries another value; written after the first.
    t_y = np.r_[t, t[twice]]
    y_all = np.r_[y, y[twice] + rng.normal(0.0, 3.0, twice.size)]
    return write_joint_state_bag(path, {'/plant/input': (t, ['u'], u.reshape(-1, 1)),
                                        '/plant/measurement': (t_y, ['y'], y_all)})


def _fit(bag: Path, capsys: pytest.CaptureFixture[str]) -> tuple[str, float, float]:
    import re
    assert main(['fit', str(bag)]) == 0
    out = capsys.readouterr().out
    values = [float(re.search(rf'^\s+{label}\s+(\S+)', out, re.M)[1])  # type: ignore[index]
              for label in (r'T \[s\]', 'K')]
    return out, values[0], values[1]


def test_duplicate_stamps_are_dropped_and_counted(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25 item 3: 1 % duplicated stamps gave T = 5.080, K = 1.968 with no warning."""
    _, t_clean, k_clean = _fit(_fopdt_bag(tmp_path / 'clean', 0.0), capsys)
    out, t_dup, k_dup = _fit(_fopdt_bag(tmp_path / 'one', 0.01), capsys)
    assert '/plant/measurement: 30 duplicate stamps dropped (the first of each kept)' in out
    assert t_dup == pytest.approx(t_clean, abs=1e-9) and k_dup == pytest.approx(k_clean, abs=1e-9)
    assert abs(t_dup - 5.0) < 0.1 and abs(k_dup - 2.0) < 0.04
    out, _, _ = _fit(_fopdt_bag(tmp_path / 'three', 0.03), capsys)
    assert '3000 samples, dt = 0.1 s, 299.9 s, 0 gap(s)' in out
    assert '90 duplicate stamps dropped' in out


def test_align_io_drops_duplicate_stamps_of_any_signal() -> None:
    """Signals built by API users go through the same rule (the first of each stamp kept)."""
    from sysid.bag.datatypes import Signal
    from sysid.ident.data import align_io
    t = np.arange(10) * 0.1
    u = Signal('u', '', ('u',), t, np.ones((10, 1)), 'header', ())
    y_values = np.insert(np.arange(10.0), 4, 99.0)[:, None]  # a second sample at t[3]
    y = Signal('y', '', ('y',), np.insert(t, 4, t[3]), y_values, 'header', ())
    data = align_io(u, y)
    assert data.N == 10 and 99.0 not in data.y
    assert any('y: 1 duplicate stamps dropped' in p for p in data.problems)


def test_a_restarted_run_is_not_taken_for_duplicates() -> None:
    """A second run starting again at 0 repeats the stamps of the first: kept, not dropped."""
    from sysid.bag.stamps import first_of_each_stamp
    run = np.arange(5) * 0.1
    t = np.r_[np.insert(run, 3, run[2]), run, 0.4, 0.4]
    assert first_of_each_stamp(t).tolist() == [True] * 3 + [False] + [True] * 7 + [False] * 2


# ------------------------------------------------- the reader contract for bags (13-15)

def _one_error(capsys: pytest.CaptureFixture[str], argv: list[str], expected: str) -> None:
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('sysid: error: ') and expected in err, err


@pytest.mark.parametrize('kind', ['fifo', 'dev_zero', 'deep', 'non_utf8'])
def test_metadata_under_the_reader_contract(clean_bag: Path, tmp_path: Path, kind: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25 items 13, 15: a FIFO hung, /dev/zero read 16 GB, deep YAML RecursionError."""
    import os
    bag, _ = _copy(clean_bag, tmp_path / 'bag')
    meta = bag / 'metadata.yaml'
    meta.unlink()
    if kind == 'fifo':
        os.mkfifo(meta)
    elif kind == 'dev_zero':
        meta.symlink_to('/dev/zero')
    elif kind == 'deep':
        meta.write_text('a: ' + '[' * 5000 + ']' * 5000)
    else:
        meta.write_bytes(b'rosbag2_bagfile_information: {storage_identifier: \xff}')
    expected = {'fifo': 'is a FIFO', 'dev_zero': 'is a character device',
                'deep': 'nested more than 64', 'non_utf8': 'not UTF-8'}[kind]
    for command in ('info', 'fit'):
        _one_error(capsys, [command, str(bag)], expected)


def test_a_storage_file_that_is_a_fifo_is_refused(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    import os
    os.mkfifo(tmp_path / 'x.mcap')
    _one_error(capsys, ['info', str(tmp_path)], 'is a FIFO')


def test_a_truncated_db3_bag_is_one_line_at_every_cut(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25 item 14: a cut-off .db3 raised apsw.CorruptError (a traceback)."""
    t = np.arange(300) * 0.1
    bag = write_joint_state_bag(tmp_path / 'bag', {
        '/plant/input': (t, ['u'], np.sin(t)), '/plant/measurement': (t, ['y'], np.cos(t))},
        storage='sqlite3')
    data = next(bag.glob('*.db3')).read_bytes()
    cut = tmp_path / 'cut.db3'
    for size in range(0, len(data), 1024):
        cut.write_bytes(data[:size])
        for command in ('info', 'fit'):
            code = main([command, str(cut)])
            err = capsys.readouterr().err
            assert code in (0, 1) and err.count('sysid: error:') == code, (size, err)


def test_a_non_utf8_bag_path_with_out(clean_bag: Path, tmp_path: Path) -> None:
    """Issue 25 item 14: the params file's comment raised UnicodeEncodeError."""
    import os
    name = os.fsdecode(b'b\xffg')
    bag = _fopdt_bag(tmp_path / name, 0.0)
    out = tmp_path / 'm.yaml'
    assert main(['fit', str(bag), '--out', str(out)]) == 0
    assert '# Source: bag ' in out.read_text() and 'b\\xffg' in out.read_text()


# ------------------------------------------------------- what replay plays (item 5, 15)

def test_playable_refuses_a_damaged_bag_unless_allowed(clean_bag: Path, tmp_path: Path) -> None:
    from sysid.bag.playing import playable
    bag, mcap = _copy(clean_bag, tmp_path / 'flipped')
    flip_in_chunk(mcap, 2)
    messages, info = read_raw_messages(bag)
    with pytest.raises(BagError, match=r'is damaged: .*chunk 2 of 13.*462 messages.*'
                                       r'allow_damaged:=true to play the 5538 messages'):
        playable(messages, info, 1.0, allow_damaged=False)
    played, notes = playable(messages, info, 1.0, allow_damaged=True)
    assert len(played) == 5538 and 'chunk 2 of 13' in notes[0]
    clean, info = read_raw_messages(clean_bag)
    assert playable(clean, info, 1.0, allow_damaged=False) == (clean, [])


def test_playable_refuses_a_message_logged_in_2038(tmp_path: Path) -> None:
    """Issue 25 item 15: one log time in 2038 made replay wait 24 days."""
    from sysid.bag.playing import playable
    t = 1.7e9 + np.arange(100) * 0.1
    bag = write_joint_state_bag(tmp_path / 'bag', {
        '/plant/input': (np.r_[t, 2.1e9], ['u'], np.ones(101)),
        '/plant/measurement': (t, ['y'], np.ones(100))})
    messages, info = read_raw_messages(bag)
    with pytest.raises(BagError, match=r'1 message\(s\) are logged far from the others '
                       r'\(first: /plant/input at 2036-.*the other 200 span .*9.9 s.*12.7 years'):
        playable(messages, info, 1.0, allow_damaged=False)
    played, notes = playable(messages, info, 1.0, allow_damaged=True)
    assert len(played) == 200 and 'skipped them' in notes[0]
    # An idle hour in a recording of 3 hours is played as it was recorded.
    t = np.r_[np.arange(3600.0), 7200.0 + np.arange(7200.0)]
    bag = write_joint_state_bag(tmp_path / 'idle', {'/plant/input': (t, ['u'], 0.0 * t)})
    messages, info = read_raw_messages(bag)
    assert len(playable(messages, info, 1.0, allow_damaged=False)[0]) == t.size
