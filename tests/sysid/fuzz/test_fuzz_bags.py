"""
Fuzzed bags (issue 25): malformed metadata.yaml beside a valid .mcap, and a valid small bag
cut at any point or with random bit flips, under `sysid info`, `info --verify` and `fit`.

Each command must exit 0, or 1 with one `sysid: error:` line (harness.assert_clean), within
the harness's time and memory bounds. The bag is short (200 samples) so that a fit is cheap.
"""
from __future__ import annotations

from pathlib import Path
import shutil
import tempfile
from typing import Any

from harness import assert_clean
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from sysid.bag.writing import write_joint_state_bag

from support import FUZZ_EXAMPLES

COMMANDS = (['info'], ['info', '--verify'], ['fit'])
FIELDS = ('version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
          'topics_with_message_count', 'compression_format', 'compression_mode',
          'relative_file_paths', 'files', 'custom_data', 'ros_distro')


def small_bag(folder: Path) -> Path:
    """A bag of 200 samples: a square-wave input and the first-order output."""
    t = np.arange(200) * 0.1
    u = np.where((np.arange(200) // 7) % 2 == 0, 1.0, -1.0)
    y = np.convolve(u, 0.1 * 0.9 ** np.arange(60))[:200]
    return write_joint_state_bag(folder / 'bag', {'/plant/input': (t, ['u'], u),
                                                  '/plant/measurement': (t, ['y'], y)})


@pytest.fixture(scope='module')
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return small_bag(tmp_path_factory.mktemp('template'))


def _copy(template: Path, folder: Path) -> tuple[Path, Path]:
    bag = folder / 'bag'
    shutil.copytree(template, bag)
    return bag, next(bag.glob('*.mcap'))


# Values of every type a YAML field can take, deep and huge ones included.
_scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=30))
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)


def _valid_metadata(template: Path) -> dict[str, Any]:
    loaded: dict[str, Any] = yaml.safe_load((template / 'metadata.yaml').read_text())
    return loaded


@st.composite
def metadata_texts(draw: st.DrawFn, template: Path) -> bytes:
    """metadata.yaml: a field of the valid one changed, or text that is not a mapping."""
    # 'huge' (16 MiB read each time) drawn rarely: it is one case, however often it is run.
    kind = draw(st.sampled_from(['field'] * 4 + ['drop', 'deep', 'bytes', 'empty', 'top'] * 2 +
                                ['huge']))
    if kind == 'deep':
        depth = draw(st.integers(60, 5000))
        return ('rosbag2_bagfile_information: ' + '[' * depth + ']' * depth).encode()
    if kind == 'huge':
        return b'rosbag2_bagfile_information:\n  ros_distro: ' + b'x' * (17 * 2**20)
    if kind == 'bytes':
        return draw(st.binary(max_size=200))
    if kind == 'empty':
        return b''
    meta = _valid_metadata(template)
    info = meta['rosbag2_bagfile_information']
    if kind == 'top':
        return yaml.safe_dump({'rosbag2_bagfile_information': draw(_values)}).encode()
    field = draw(st.sampled_from(FIELDS))
    if kind == 'drop':
        info.pop(field, None)
    else:
        info[field] = draw(_values)
    return yaml.safe_dump(meta).encode()


@settings(max_examples=FUZZ_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_malformed_metadata(template: Path, data: st.DataObject) -> None:
    text = data.draw(metadata_texts(template))
    with tempfile.TemporaryDirectory() as folder:
        bag, _ = _copy(template, Path(folder))
        (bag / 'metadata.yaml').write_bytes(text)
        # info --verify runs info's reading too; fit on one in ten (it reads the same
        # metadata, and a fit on each would take most of the time).
        assert_clean(['info', '--verify', str(bag)])
        if data.draw(st.integers(0, 9)) == 0:
            assert_clean(['fit', str(bag)])


@settings(max_examples=FUZZ_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(fraction=st.floats(0.0, 1.0), single_file=st.booleans(), command=st.sampled_from(COMMANDS))
def test_truncated_bag(template: Path, fraction: float, single_file: bool,
                       command: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        bag, mcap = _copy(template, Path(folder))
        data = mcap.read_bytes()
        mcap.write_bytes(data[:int(fraction * len(data))])
        assert_clean([*command, str(mcap if single_file else bag)])


@settings(max_examples=FUZZ_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 7)),
                      min_size=1, max_size=4),
       command=st.sampled_from(COMMANDS))
def test_bit_flips(template: Path, flips: list[tuple[float, int]], command: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        bag, mcap = _copy(template, Path(folder))
        data = bytearray(mcap.read_bytes())
        for at, bit in {(int(where * len(data)), bit) for where, bit in flips}:  # each once
            data[at] ^= 1 << bit
        mcap.write_bytes(bytes(data))
        outcome = assert_clean([*command, str(bag)])
        if command == ['info', '--verify']:
            assert outcome.code == 1, outcome.out  # every flip is caught by some CRC
