"""
Fuzz the options of every ``sysid`` subcommand but info (issue 25, item 14; fuse: issue 23).

Each example gives one subcommand a few options with hostile values (huge, tiny, negative,
zero, NaN, inf, text, empty) on one small valid bag and model file, made once per module,
and checks the harness contract: exit 0, or one line ``sysid: error:`` (exit 1), or
argparse's usage error (exit 2), within the harness's time and memory bounds.
"""
from __future__ import annotations

from pathlib import Path
import tempfile
from typing import Iterator

from harness import assert_clean
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from sysid.bag.writing import write_joint_state_bag
from sysid.io.modelfile import write_model_file
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

from support import FUZZ_EXAMPLES, REPO

FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

#: Hostile option values: the edges of every range and what is not a number at all.
VALUES = st.one_of(
    st.sampled_from(['0', '-1', '1', '2', '3', '0.5', '1e308', '-1e308', '1e-300', 'nan',
                     'inf', '-inf', '', 'abc', '1e12', str(10**12), str(10**400), '7',
                     '1000', '0.999', '1e9', '-0']),
    st.integers(-10, 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr))
TOPICS = st.sampled_from(['plant/input', 'plant/measurement', '/plant/input:u', '1bad', 'a b',
                          'p//q', 'p/', '', ':', 'plant/measurement:nope', 'é', 'x' * 300])

FIT_OPTIONS = ('--tau', '--max-delay', '--validation-fraction', '--dt', '--segment', '--na',
               '--nb', '--nc', '--nd', '--nf', '--nk', '--order', '--horizon', '--max-order',
               '--max-nk', '--lowpass', '--downsample', '--clip-outliers', '--jobs')
FIT_MODELS = ('fopdt', 'arx', 'armax', 'oe', 'bj', 'ss', 'tank')
#: The automatic order search of the prediction-error models fits (max-nk + 1) max-order
#: candidates by iterative minimization: valid large values take minutes, beyond the
#: harness's bound, so those two options are fuzzed with arx and ss only.
SLOW_SEARCH = ('armax', 'oe', 'bj')
EXCITE_OPTIONS = ('--level', '--amplitude', '--period', '--bits', '--seed', '--f0', '--f1',
                  '--sweep-time', '--step-time', '--design-T', '--design-delay')
EXCITE_TYPES = ('prbs', 'rbs', 'chirp', 'multisine', 'step', 'updown', 'constant')


@pytest.fixture(scope='module')
def files() -> Iterator[dict[str, Path]]:
    """A 300-sample FOPDT bag, a 2-state model file at its Ts and one at twice it."""
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        dt = 0.1
        u = make_excitation('prbs', dt=dt, period=1.5, seed=1).signal(300)
        y = simulate(first_order_plus_dead_time(5.0, 2.0, 1.0, dt), u, [[0.0]], [[1e-3]],
                     seed=1).y
        t = np.arange(300) * dt
        bag = write_joint_state_bag(root / 'bag', {'/plant/input': (t, ['u'], u),
                                                   '/plant/measurement': (t, ['y'], y)})
        models = {}
        for name, ts in (('model', dt), ('model2', 2 * dt)):
            lm = LinearModel.from_matrices(np.diag([0.9, 0.5]), np.ones((2, 1)),
                                           np.ones((1, 2)), np.zeros((1, 1)), dt=ts,
                                           input_names=['u'], output_names=['y'])
            models[name] = write_model_file(root / f'{name}.yaml', lm, np.eye(2) * 1e-3,
                                            np.eye(1) * 1e-2, u0=np.zeros(1), y0=np.zeros(1),
                                            K=np.zeros((2, 1)), info={'label': name})
        yield {'bag': bag, **models, 'fusion_bag': _fusion_bag(root / 'fusion_bag')}


def _fusion_bag(path: Path) -> Path:
    """60 samples of config/tank_fusion.yaml's topics: three sensors, input and state."""
    rng = np.random.default_rng(4)
    t = 1000.0 + np.arange(60) * 0.05
    level = 1.0 + np.cumsum(rng.normal(0.0, 0.01, 60))
    return write_joint_state_bag(path, {
        '/plant/ultrasonic': (t, ['level_ultrasonic'], level[:, None] + 0.1),
        '/plant/pressure': (t[::10], ['level_pressure'], level[::10, None]),
        '/plant/flow': (t[::3], ['outflow'], np.zeros((20, 1))),
        '/plant/input': (t, ['pump'], np.full((60, 1), 5.0)),
        '/plant/state': (t, ['level', 'disturbance'], np.c_[level, np.zeros(60)])})


def _options(names: tuple[str, ...]) -> st.SearchStrategy[list[str]]:
    pairs = st.lists(st.tuples(st.sampled_from(names), VALUES), min_size=1, max_size=3)
    return pairs.map(lambda items: [part for pair in items for part in pair])


@FUZZ
@given(model=st.sampled_from(FIT_MODELS), options=_options(FIT_OPTIONS))
def test_fit_options(files: dict[str, Path], model: str, options: list[str]) -> None:
    if model in SLOW_SEARCH:  # a small search (its default takes 20 s here)
        options = ['--max-order', '2', '--max-nk', '1',
                   *[part.replace('--max-order', '--order').replace('--max-nk', '--nk')
                     for part in options]]
    with tempfile.TemporaryDirectory() as out:
        assert_clean(['fit', str(files['bag']), '--model', model, *options, '--out',
                      str(Path(out) / 'm.yaml')])


@FUZZ
@given(command=st.sampled_from(['compare', 'resid']), model=st.sampled_from(['model', 'model2']),
       option=st.sampled_from(['--horizons', '--lags', '--dt', '--input', '--output']),
       value=st.one_of(VALUES, TOPICS, st.lists(VALUES, max_size=3).map(','.join)))
def test_compare_and_resid_options(files: dict[str, Path], command: str, model: str,
                                   option: str, value: str) -> None:
    if (command, option) in (('compare', '--lags'), ('resid', '--horizons')):
        option = '--dt'
    assert_clean([command, str(files['bag']), str(files[model]), f'{option}={value}'])


@FUZZ
@given(pade=VALUES, plots=st.booleans(), dt=st.one_of(st.none(), VALUES))
def test_show_options(files: dict[str, Path], pade: str, plots: bool, dt: str | None) -> None:
    with tempfile.TemporaryDirectory() as out:
        argv = ['show', str(files['model']), f'--pade={pade}']
        if plots:
            argv += ['--bode', str(Path(out) / 'b.png'), '--bag', str(files['bag'])]
        if dt is not None:
            argv.append(f'--dt={dt}')
        assert_clean(argv)


@FUZZ
@given(kind=st.sampled_from(EXCITE_TYPES), dt=VALUES,
       samples=st.one_of(st.sampled_from(['0', '-1', '', 'nan', '1e12', str(10**12),
                                          str(10**400), '1']),
                         st.integers(1, 5000).map(str)),
       options=_options(EXCITE_OPTIONS), bag=st.booleans(), topic=TOPICS)
def test_excite_options(kind: str, dt: str, samples: str, options: list[str], bag: bool,
                        topic: str) -> None:
    with tempfile.TemporaryDirectory() as out:
        target = Path(out) / ('u' if bag else 'u.csv')
        argv = ['excite', '--type', kind, f'--dt={dt}', f'--samples={samples}', *options,
                '--out', str(target)]
        outcome = assert_clean([*argv, f'--topic={topic}'] if bag else argv)
        if outcome.code == 0 and not bag:
            written = np.loadtxt(target, delimiter=',', skiprows=1, ndmin=2)
            assert np.isfinite(written).all(), argv


@FUZZ
@given(specs=st.lists(st.tuples(TOPICS, st.sampled_from(['a', 'b', 'a,b', 'x=a', 'c', ''])),
                      max_size=3),
       dt=st.one_of(st.none(), VALUES), back=st.booleans())
def test_convert_options(files: dict[str, Path], specs: list[tuple[str, str]],
                         dt: str | None, back: bool) -> None:
    with tempfile.TemporaryDirectory() as out:
        root = Path(out)
        if back:  # bag -> CSV, --topic names topics of the bag
            argv = ['convert', str(files['bag']), '--out', str(root / 'o.csv'),
                    *[f'--topic={topic}' for topic, _ in specs]]
        else:
            (root / 'in.csv').write_text('t,a,b\n0,1,2\n0.1,2,3\n0.2,3,4\n')
            argv = ['convert', str(root / 'in.csv'), '--out', str(root / 'bag'),
                    *[f'--topic={topic}:{channels}' for topic, channels in specs]]
        if dt is not None:
            argv.append(f'--dt={dt}')
        assert_clean(argv)


@FUZZ
@given(skip=st.one_of(st.none(), VALUES), order=st.sampled_from(['stamp', 'arrival', 'x', '']),
       state_topic=st.one_of(st.none(), TOPICS),
       node=st.sampled_from(['kalman', 'plant', 'nope', '', '/**']), outputs=st.booleans(),
       observer=st.booleans())
def test_fuse_options(files: dict[str, Path], skip: str | None, order: str,
                      state_topic: str | None, node: str, outputs: bool,
                      observer: bool) -> None:
    with tempfile.TemporaryDirectory() as out:
        argv = ['fuse', str(files['fusion_bag']), '--params',
                str(REPO / 'config' / 'tank_fusion.yaml'), f'--node={node}', f'--order={order}']
        argv += [] if skip is None else [f'--skip={skip}']
        argv += [] if state_topic is None else [f'--state-topic={state_topic}']
        argv += ['--observer'] if observer else []
        if outputs:  # (the plot takes no option: drawn in tests/sysid/test_fuse_bag.py)
            argv += ['--out', str(Path(out) / 'f.csv')]
        assert_clean(argv)
