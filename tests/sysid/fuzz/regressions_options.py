"""
Option and convert cases that failed before issue 25's fixes (tracebacks, hangs, a 7 TiB
allocation, silently wrong output); each now ends in the one line it expects.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from corpus import Case
import numpy as np

from sysid.bag.writing import write_joint_state_bag
from sysid.io.modelfile import write_model_file
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel
from sysid.models.tanks import tank_model
from sysid.sim.excitation import make_excitation
from sysid.sim.nonlinear import simulate_nonlinear
from sysid.sim.plant import simulate


def _bag(folder: Path) -> str:
    """A 300-sample FOPDT bag at dt = 0.1 s."""
    u = make_excitation('prbs', dt=0.1, period=1.5, seed=1).signal(300)
    y = simulate(first_order_plus_dead_time(5.0, 2.0, 1.0, 0.1), u, [[0.0]], [[1e-3]],
                 seed=1).y
    t = np.arange(300) * 0.1
    return str(write_joint_state_bag(folder / 'bag', {'/plant/input': (t, ['u'], u),
                                                      '/plant/measurement': (t, ['y'], y)}))


def _tank_bag(folder: Path) -> str:
    params = {'dt': 2.0, 'area': 1.0, 'k_pump': 0.01, 'k_valve': 0.025, 'substeps': 2}
    u = make_excitation('prbs', dt=2.0, level=1.6, amplitude=0.9, period=40.0,
                        seed=8).signal(300)[:, 0]
    y = simulate_nonlinear(tank_model(params), u, np.zeros((1, 1)), [[1e-4]], x0=[0.2],
                           seed=3).y
    t = np.arange(300) * 2.0
    return str(write_joint_state_bag(folder / 'tank', {
        '/plant/input': (t, ['pump'], u.reshape(-1, 1)), '/plant/measurement': (t, ['level'], y)}))


def _model(folder: Path, states: int, dt: float = 0.1) -> str:
    model = LinearModel.from_matrices(np.diag(np.linspace(0.1, 0.9, states)),
                                      np.ones((states, 1)), np.ones((1, states)) / states,
                                      np.zeros((1, 1)), dt=dt, input_names=['u'],
                                      output_names=['y'])
    return str(write_model_file(folder / f'model{states}.yaml', model, np.eye(states) * 1e-3,
                                np.eye(1) * 1e-2, u0=np.zeros(1), y0=np.zeros(1),
                                K=np.zeros((states, 1)), info={'label': f'n{states}'}))


def _csv(folder: Path) -> str:
    path = folder / 'data.csv'
    path.write_text('t,a,b\n0,1,2\n0.1,2,3\n0.2,3,4\n')
    return str(path)


def _fit(*options: str) -> Callable[[Path], list[str]]:
    return lambda folder: ['fit', _bag(folder), *options]


def _tank(param: str) -> Callable[[Path], list[str]]:
    return lambda folder: ['fit', _tank_bag(folder), '--model', 'tank', '--param', param]


def _excite(folder: Path, *options: str) -> list[str]:
    return ['excite', '--dt', '0.1', '--out', str(folder / 'u.csv'), *options]  # last wins


CASES = [
    # ValueError tracebacks from the subspace and ARX code before.
    Case('fit_ss_horizon_0', _fit('--model', 'ss', '--horizon', '0'),
         '--horizon must be an integer >= 1'),
    # Found by the fuzz suite in a fresh-clone run: the order table of --model ss had no
    # candidate with one block row (numpy's "zero-size array to reduction" traceback).
    Case('fit_ss_horizon_1', _fit('--model', 'ss', '--horizon', '1'),
         'horizon 1 leaves no model order to choose from'),
    Case('fit_lowpass_nan', _fit('--model', 'arx', '--lowpass', 'nan'),
         '--lowpass must be a finite number'),
    Case('fit_lowpass_1e-9', _fit('--model', 'arx', '--lowpass', '1e-9'),
         'below 1/(record length)'),
    # Accepted silently before.
    Case('fit_clip_outliers_0', _fit('--model', 'arx', '--clip-outliers', '0'),
         '--clip-outliers must be a finite number > 0'),
    Case('fit_clip_outliers_negative', _fit('--model', 'arx', '--clip-outliers', '-1'),
         '--clip-outliers must be a finite number > 0'),
    # scipy's "Residuals are not finite in the initial point" traceback; a hang; a cut.
    Case('fit_tank_k_pump_1e308', _tank('k_pump=1e308'), 'is not finite'),
    Case('fit_tank_substeps_1e9', _tank('substeps=1e9'), '--param substeps must be a whole'),
    Case('fit_tank_substeps_2.5', _tank('substeps=2.5'), '--param substeps must be a whole'),
    # ZeroDivisionError in control.pade; large models' poles came out wrong (50 states of
    # poles in [0.1, 0.9] showed |z| = 1.66) and 400 states' Bode diagram took minutes.
    Case('show_pade_1000', lambda folder: ['show', _model(folder, 2), '--pade', '1000'],
         '--pade must be an integer >= 1 and <= 20'),
    Case('show_100_states', lambda folder: ['show', _model(folder, 100), '--bode',
                                            str(folder / 'b.png')],
         'sysid show handles models of at most 30'),
    # A 7 TiB allocation (numpy's MemoryError traceback); an all-inf CSV written.
    Case('excite_samples_1e12', lambda folder: _excite(folder, '--samples', str(10**12)),
         'would need about'),
    Case('excite_inf_signal', lambda folder: _excite(folder, '--samples', '10', '--level',
                                                     '1e308', '--amplitude', '1e308'),
         'is not finite'),
    Case('excite_inf_times', lambda folder: _excite(folder, '--samples', '3', '--dt',
                                                    '1e308'), 'sample times are not finite'),
    Case('excite_bag_beyond_ros_time', lambda folder: [
        'excite', '--dt', '356913957', '--samples', '10', '--out', str(folder / 'bag')],
        'beyond what a bag stamp holds'),
    # rosbags' WriterError traceback; a name written that replay refuses.
    Case('convert_topic_twice', lambda folder: ['convert', _csv(folder), '--out',
                                                str(folder / 'bag'), '--topic', 'p:a',
                                                '--topic', '/p:b'], 'is given twice'),
    Case('convert_invalid_topic', lambda folder: ['convert', _csv(folder), '--out',
                                                  str(folder / 'bag'), '--topic', '1bad:a'],
         'not a valid ROS topic name'),
    # A model of Ts 0.15 s run on 0.1 s samples without a word.
    Case('compare_ts_no_multiple', lambda folder: ['compare', _bag(folder),
                                                   _model(folder, 1, dt=0.15)],
         'not a whole multiple'),
    # fuse --skip of 2^63 ns: an int64 overflow traceback (the options fuzz, issue 23).
    Case('fuse_skip_beyond_int64', lambda folder: [
        'fuse', _fusion_bag(folder), '--params',
        str(Path(__file__).resolve().parents[3] / 'config' / 'tank_fusion.yaml'),
        '--skip', '9223372037.0'], ''),
]


def _fusion_bag(folder: Path) -> str:
    """20 samples of config/tank_fusion.yaml's ultrasonic, pressure, flow and input topics."""
    t = 1000.0 + np.arange(20) * 0.05
    return str(write_joint_state_bag(folder / 'fusion', {
        '/plant/ultrasonic': (t, ['level_ultrasonic'], np.ones((20, 1))),
        '/plant/pressure': (t[::10], ['level_pressure'], np.ones((2, 1))),
        '/plant/flow': (t[::5], ['outflow'], np.zeros((4, 1))),
        '/plant/input': (t, ['pump'], np.zeros((20, 1)))}))
