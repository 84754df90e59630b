"""
Corrupted bags and hostile names (issue 8): CRCs written and checked, decode failures
counted, bag-derived strings unable to inject keys into a params file.
"""
from __future__ import annotations

from pathlib import Path

from mcap.records import Chunk
from mcap.stream_reader import StreamReader
import numpy as np
import pytest
import yaml

from sysid.bag.writing import BagWriter, write_joint_state_bag
from sysid.cli import main
from sysid.ident.data import IOData
from sysid.ident.fopdt.fit import fit_fopdt
from sysid.ident.greybox import GreyBoxFit
from sysid.io.greybox_params import write_greybox_params
from sysid.io.modelfile import write_model_file
from sysid.io.paramfile import comment_text, write_fopdt_params
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

DT = 0.1


def _bag(path: Path, n: int = 300) -> Path:
    t = np.arange(n) * DT
    return write_joint_state_bag(path, {'/plant/input': (t, ['u'], np.sin(t)),
                                        '/plant/measurement': (t, ['y'], np.cos(t))})


def _chunks(mcap: Path) -> list[Chunk]:
    with mcap.open('rb') as file:
        return [r for r in StreamReader(file, emit_chunks=True).records if isinstance(r, Chunk)]


def test_the_writer_stores_real_chunk_crcs(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    bag = _bag(tmp_path / 'bag')
    chunks = _chunks(next(bag.glob('*.mcap')))
    assert chunks and all(chunk.uncompressed_crc != 0 for chunk in chunks)
    assert main(['info', str(bag), '--verify']) == 0
    out = capsys.readouterr().out
    assert '1 chunk(s), 1 with a CRC (checked), 0 without' in out
    assert '/plant/measurement: 300 message(s) decoded, 0 failed' in out
    assert 'verified: every CRC present matches' in out


def test_a_bit_flip_is_found(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8: a flipped bit changed a value and info said "closed cleanly: yes"."""
    bag = _bag(tmp_path / 'bag')
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3] ^= 0x04  # inside the only chunk's message data
    mcap.write_bytes(bytes(data))
    assert main(['info', str(bag)]) == 0  # from the summary: the chunks are not read
    capsys.readouterr()
    assert main(['info', '--verify', str(bag)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'is corrupt' in err and 'crc validation failed' in err
    assert main(['fit', str(bag)]) == 1
    assert 'crc validation failed' in capsys.readouterr().err


def test_undecodable_messages_are_counted(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A message whose CDR does not decode (valid CRC) is skipped and counted by fit."""
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(1200).reshape(-1)
    y = simulate(first_order_plus_dead_time(5.0, 2.0, 1.0, DT), u, [[1e-4]], [[0.01]],
                 seed=1).y.reshape(-1)
    path = tmp_path / 'bad_cdr'
    writer = BagWriter(path)
    store = writer.typestore
    joint, header = store.types['sensor_msgs/msg/JointState'], store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    for topic in ('/plant/input', '/plant/measurement'):
        writer.add_topic(topic, 'sensor_msgs/msg/JointState')
    for k in range(u.size):
        ns = k * 100_000_000
        for topic, name, value in (('/plant/input', 'u', u[k]), ('/plant/measurement', 'y', y[k])):
            msg = joint(header=header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9),
                                      frame_id=''), name=[name], position=np.array([value]),
                        velocity=np.zeros(0), effort=np.zeros(0))
            data = bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
            if topic == '/plant/measurement' and k in (100, 500, 900):
                data = data[:10]  # cut off: does not decode
            writer.write(topic, ns + 1, data)
    writer.close()
    assert main(['fit', str(path)]) == 0
    out = capsys.readouterr().out
    assert '3 message(s) of /plant/measurement could not be decoded and were skipped' in out
    assert main(['info', str(path), '--verify']) == 1
    captured = capsys.readouterr()
    assert '/plant/measurement: 1197 message(s) decoded, 3 failed' in captured.out
    assert captured.err.startswith('sysid: error: bag ') and 'do not decode' in captured.err


HOSTILE = ['y\nmodel.T: 99.0', 'y\rnoise.R: [0.0]', 'y\x85Ts: 9.0', 'y\u2028mode: x',
           'y\u2029x0: [1.0]', 'a"b\'c: d # e', 'yes', '', '\x00\x1b[2J', 'ünïcödé']


@pytest.mark.parametrize('name', HOSTILE)
def test_hostile_names_cannot_inject_keys(tmp_path: Path, name: str) -> None:
    """Issue 8: names from the bag went into the comment header replacing only \\n."""
    rng = np.random.default_rng(0)
    u = np.repeat(rng.choice([-1.0, 1.0], 60), 20)
    y = simulate(first_order_plus_dead_time(5.0, 2.0, 1.0, DT), u, [[1e-4]], [[0.01]],
                 seed=1).y.reshape(-1)
    fit = fit_fopdt(IOData.from_arrays(u, y, DT, input_name=name, output_name=name + 'o'))
    out = write_fopdt_params(tmp_path / 'model.yaml', fit, source=f'bag {name}, topic {name}')
    document = yaml.safe_load(out.read_text(encoding='utf-8'))
    assert set(document) == {'/**'}
    for section in document.values():
        params = section['ros__parameters']
        assert set(params) == {'Ts', 'model', 'noise'}
        assert set(params['model']) == {'type', 'T', 'K', 'tau', 'input_names', 'output_names'}
        assert params['model']['input_names'] == [name]
        assert params['model']['output_names'] == [name + 'o']
        assert params['Ts'] == DT
    for line in out.read_text(encoding='utf-8').split('\n'):
        assert not line.startswith('#') or comment_text(line) == line


def test_comment_text_strips_every_yaml_line_break() -> None:
    assert comment_text('a\nb\rc\x85d\u2028e\u2029f\x0bg') == 'a b c d e f g'



@pytest.mark.parametrize('name', HOSTILE)
def test_hostile_names_cannot_inject_keys_into_model_and_greybox_files(
        tmp_path: Path, name: str) -> None:
    """The state-space and grey-box writers take the same names and header text."""
    model = LinearModel.from_matrices([[0.9]], [[0.1]], [[1.0]], dt=DT, input_names=[name],
                                      output_names=[name + 'o'])
    out = write_model_file(tmp_path / 'ss.yaml', model, [[1e-4]], [[0.01]],
                           info={'label': name}, header=[f'fitted on bag {name}'])
    document = yaml.safe_load(out.read_text(encoding='utf-8'))
    assert set(document) == {'/**', 'sysid'}
    assert document['sysid']['ros__parameters'] == {'label': name}
    for node in ('/**',):
        params = document[node]['ros__parameters']
        assert set(params) == {'Ts', 'model', 'noise'}
        assert params['model']['input_names'] == [name]
        assert params['model']['output_names'] == [name + 'o']
    fit = GreyBoxFit(family='tank', parameters={'a': 1.0}, free=('a',), estimate={'a': 1.0},
                     std={'a': 0.1}, ci={'a': (0.8, 1.2)}, x0=np.array([1.0]), sigma2=1e-4,
                     n_estimation=10, n_validation=0, nrmse_estimation=90.0,
                     nrmse_validation=None, rms_validation=None, y_sim=np.zeros(10))
    out = write_greybox_params(tmp_path / 'gb.yaml', fit, DT, 1, source=f'bag {name}',
                               entry_point=f'pkg.mod:{name}')
    document = yaml.safe_load(out.read_text(encoding='utf-8'))
    assert set(document) == {'/**'}
    for section in document.values():
        params = section['ros__parameters']
        assert set(params) == {'Ts', 'model', 'noise', 'x0', 'mode', 'P0'}
        assert params['model']['entry_point'] == f'pkg.mod:{name}'
    for path in (tmp_path / 'ss.yaml', tmp_path / 'gb.yaml'):
        for line in path.read_text(encoding='utf-8').split('\n'):
            assert not line.startswith('#') or comment_text(line) == line
