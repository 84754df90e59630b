"""
Fuzz the YAML files a user hands sysid and the nodes: model files and params files.

Model files: every field of the files ``sysid fit --out`` writes (fopdt, arx and ss; node
sections and the ``sysid`` section) replaced by a value of any type, removed, or joined by
an unknown key; the valid files truncated at any cut point and patched with any bytes
(non-UTF-8 included); documents nested thousands deep, huge, empty, aliased or with a key
given twice. Each is read by :func:`sysid.io.modelfile.read_model_file`, then run through ``sysid
compare DATA MODEL`` and, when that succeeded, ``sysid
show MODEL``, under the fuzz contract of harness.py (exit 0, or one ``sysid: error:`` line,
within 20 s and 4 GiB); a file the reader refuses must be refused in one line. The data
(a CSV file, which reads faster than a bag) and the fits are made once per module.

Params files: the shipped config files with any field replaced, read by
:func:`sysid.io.config.load_params` and built into the node's model and estimator
(:func:`sysid.io.config.kalman_from_params`, :func:`sysid.io.nonlinear.estimator_from_params`,
the plant's model and simulator, the observer and rls builders): a SysidError of one line or
a valid result, within the same bounds. FUZZ_EXAMPLES examples per reader (200 in make test).
"""
from __future__ import annotations

import atexit
from functools import lru_cache
from pathlib import Path
import shutil
import tempfile
from typing import Any, Callable

from harness import _bounded, assert_clean  # _bounded: the same time and memory bound
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import yaml

from sysid.errors import SysidError

from support import FUZZ_EXAMPLES, REPO

FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
DT = 0.1
N = 200
IO = ['--input', 'u', '--output', 'y']
_FOLDER = Path(tempfile.mkdtemp(prefix='fuzz_yaml_'))
atexit.register(shutil.rmtree, _FOLDER, ignore_errors=True)


@lru_cache(maxsize=1)
def _made() -> dict[str, Path]:
    """A data file and the model files ``sysid fit --out`` writes from it (once per module)."""
    from sysid.cli import main
    from sysid.models.fopdt import first_order_plus_dead_time
    from sysid.sim.excitation import make_excitation
    from sysid.sim.plant import simulate
    u = make_excitation('prbs', dt=DT, period=1.5, seed=3).signal(N)[:, 0]
    y = simulate(first_order_plus_dead_time(2.0, 1.0, 0.2, DT), u, [[0.0]], [[1e-4]],
                 seed=3).y[:, 0]
    data = _FOLDER / 'data.csv'  # a CSV reads in a tenth of a bag's time: more examples
    data.write_text('t,u,y\n' + ''.join(f'{k * DT!r},{float(a)!r},{float(b)!r}\n'
                                        for k, (a, b) in enumerate(zip(u, y))))
    files = {'data': data}
    for kind in ('fopdt', 'arx', 'ss'):
        files[kind] = _FOLDER / f'{kind}.yaml'
        order = ['--order', '1'] if kind == 'ss' else []  # n = 1: show and compare are quick
        assert main(['fit', str(data), *IO, '--model', kind, *order, '--out',
                     str(files[kind])]) == 0
    return files


def check_model_file(write: Callable[[Path], object], show: bool = True) -> None:
    """
    Write a model file into a fresh folder; read it, then compare and show it by the CLI.

    A file the reader refuses must be refused in one line; the CLI runs (under the fuzz
    contract) on the files it reads, which are the ones with further work in them.

    """
    from sysid.io.modelfile import read_model_file
    files = _made()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'model.yaml'
        write(path)
        try:
            with _bounded():
                read_model_file(path)
        except SysidError as err:
            assert str(err) and '\n' not in str(err), str(err)
            return
        outcome = assert_clean(['compare', str(files['data']), str(path), *IO])
        if outcome.code == 0 and show:
            assert_clean(['show', str(path)])


# --- values of every type, for any field ---------------------------------------------

NUMBERS = st.sampled_from([0, 1, -1, 0.0, -0.0, 1.0, float('nan'), float('inf'),
                           -float('inf'), 1e300, -1e300, 1e-300, 5e-324, 1.7e308, 1e100,
                           1e101, 10**400, -(10**400), 2**63, 1e9, 1e-9, 0.5, 1.5, 3.0])
SCALARS = st.one_of(NUMBERS, st.none(), st.booleans(), st.floats(-10, 10),
                    st.sampled_from(['', 'abc', '1e5', '.nan', 'y', 'no', '\xff', 'x' * 5000,
                                     'state_space', 'fopdt', 'entry', 'tank', 'os:system']))
LISTS = st.one_of(st.lists(NUMBERS, max_size=20), st.lists(st.floats(-2, 2), max_size=40),
                  st.lists(SCALARS, max_size=5),
                  st.lists(st.lists(NUMBERS, max_size=3), max_size=3))
ANY_VALUE = st.one_of(SCALARS, LISTS, st.dictionaries(st.sampled_from(['a', 'A', 'T', '1']),
                                                      SCALARS, max_size=3))


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of a nested mapping, parents before children."""
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            out.append(prefix + (key,))
            out += _paths(value, prefix + (key,))
    return out


def _replaced(document: Any, path: tuple[Any, ...], value: Any, how: str) -> Any:
    """Copy of ``document`` with the entry at ``path`` replaced, removed or beside a new one."""
    copy = yaml.safe_load(yaml.safe_dump(document))
    parent = copy
    for key in path[:-1]:
        parent = parent[key]
    if how == 'remove':
        del parent[path[-1]]
    elif how == 'add':
        parent[f'{path[-1]}_extra'] = value
    else:
        parent[path[-1]] = value
    return copy


@FUZZ
@given(kind=st.sampled_from(['fopdt', 'arx', 'ss']), pick=st.integers(0, 10**6),
       value=ANY_VALUE, how=st.sampled_from(['replace', 'replace', 'replace', 'remove', 'add']),
       show=st.sampled_from([True, False, False]))
def test_model_file_with_any_field_changed(kind: str, pick: int, value: Any, how: str,
                                           show: bool) -> None:
    document = yaml.safe_load(_made()[kind].read_text())
    paths = _paths(document)
    changed = _replaced(document, paths[pick % len(paths)], value, how)

    def write(path: Path) -> None:
        path.write_text(yaml.safe_dump(changed, allow_unicode=False))
    check_model_file(write, show)  # show takes 0.16 s: on a third of the files


@FUZZ
@given(kind=st.sampled_from(['fopdt', 'arx', 'ss']), cut=st.integers(0, 10**6),
       at=st.integers(0, 10**6), patch=st.binary(max_size=4),
       encoding=st.sampled_from(['utf-8', 'utf-8', 'latin-1', 'utf-16']),
       show=st.sampled_from([True, False, False]))
def test_model_file_truncated_or_patched(kind: str, cut: int, at: int, patch: bytes,
                                         encoding: str, show: bool) -> None:
    raw = _made()[kind].read_text().replace('"u"', '"u\xe4"').encode(encoding)
    data = bytearray(raw)
    data[at % len(data):at % len(data) + len(patch)] = patch
    check_model_file(lambda path: path.write_bytes(bytes(data[:cut % (len(data) + 1)])), show)


def _shaped(shape: str, size: int) -> str:
    """A document of a pathological shape (deep, huge, aliased, duplicated, empty)."""
    return {
        'deep_list': '[' * size + ']' * size,
        'deep_map': 'kalman:\n' + ''.join(' ' * (i + 1) + f'k{i}:\n' for i in range(size)),
        'deep_flow_map': '{a: ' * size + '1' + '}' * size,
        'wide': 'kalman:\n  ros__parameters:\n    Ts: 0.1\n    model:\n      A: ['
                + ', '.join(['0.5'] * size) + ']\n',
        'aliases': 'a: &a [' + ', '.join(['1'] * 10) + ']\n' + ''.join(
            f'{chr(98 + i)}: &{chr(98 + i)} [' + ', '.join([f'*{chr(97 + i)}'] * 10) + ']\n'
            for i in range(min(size, 8))),
        'duplicate': 'kalman:\n  ros__parameters:\n' + '    Ts: 0.1\n' * min(size, 50),
        'empty': '\n' * min(size, 1000),
        'scalar': str(size),
        'tag': '!!python/object/apply:os.system ["true"]\n',
    }[shape]


@FUZZ
@given(shape=st.sampled_from(['deep_list', 'deep_map', 'deep_flow_map', 'wide', 'aliases',
                              'duplicate', 'empty', 'scalar', 'tag']),
       size=st.sampled_from([1, 2, 60, 65, 200, 3000, 20000]))
def test_model_file_of_a_pathological_shape(shape: str, size: int) -> None:
    check_model_file(lambda path: path.write_text(_shaped(shape, size)))


# --- params files, read as the nodes do ----------------------------------------------

CONFIGS = {'kalman.yaml': 'kalman', 'kalman_fopdt.yaml': 'kalman', 'kalman_tank.yaml': 'kalman',
           'kalman_tanks2.yaml': 'kalman', 'observer.yaml': 'observer', 'plant.yaml': 'plant',
           'plant_tank.yaml': 'plant', 'rls.yaml': 'rls', 'tank.yaml': 'kalman'}


def build_node_objects(path: Path, node: str) -> None:
    """Read a params file and build what the node would (raises SysidError when refused)."""
    from sysid.io.config import load_params, observer_from_params
    from sysid.io.nonlinear import (
        estimator_from_params,
        plant_model_from_params,
        rls_from_params,
        simulator_from_params,
    )
    params = load_params(path, node)
    if node == 'kalman':
        estimator_from_params(params)
    elif node == 'observer':
        observer_from_params(params)
    elif node == 'rls':
        rls_from_params(params)
    else:
        simulator_from_params(params, plant_model_from_params(params), seed=1)


@FUZZ
@given(name=st.sampled_from(sorted(CONFIGS)), pick=st.integers(0, 10**6), value=ANY_VALUE,
       how=st.sampled_from(['replace', 'replace', 'remove', 'add']))
def test_params_file_with_any_field_changed(name: str, pick: int, value: Any, how: str) -> None:
    document = yaml.safe_load((REPO / 'config' / name).read_text())
    paths = _paths(document)
    changed = _replaced(document, paths[pick % len(paths)], value, how)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_text(yaml.safe_dump(changed, allow_unicode=False))
        with _bounded():
            try:
                build_node_objects(path, CONFIGS[name])
            except SysidError as err:
                assert str(err) and '\n' not in str(err), str(err)
