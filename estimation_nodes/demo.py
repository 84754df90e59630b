"""
demo: the main job, end to end, faster than real time.

1. The water tank: plant, Kalman filter (time-varying and steady-state) and Luenberger
   observer as separate node processes over DDS; prints the RMSE of each estimate against
   the true state and plots them.
2. The tank with three sensors (config/tank_fusion.yaml: ultrasonic 20 Hz, pressure 2 Hz
   0.3 s late, outflow 6.7 Hz), each on its own topic, fused by a kalman node; prints the
   level RMSE of the fused estimate against each sensor alone and the one-topic filter of
   config/tank.yaml, writes the table and a plot.
3. The FOPDT plant (T = 5 s, K = 2, tau = 3 s) under PRBS, recorded to an MCAP bag;
   identifies T, K, tau from the bag; prints identified against true.
4. A fresh FOPDT run with one Kalman filter on the true model and one on the identified
   model; prints both RMSEs.

DDS stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on a domain id of its
own (ROS_DOMAIN_ID if set, else one picked from the process id).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import sys
import time
from typing import Callable, Sequence

import numpy as np

from estimation_nodes.pipeline import config_path, NodeSpec, params_file_for, run_pipeline, Series
from sysid.bag.signals import read_signal
from sysid.errors import SysidError
from sysid.estimators.evaluation import align_by_stamp, rmse
from sysid.estimators.fusion_bag import measured_states, predicted_at
from sysid.estimators.session import run_stamped
from sysid.ident.data import align_io
from sysid.ident.fopdt.fit import fit_fopdt
from sysid.io.config import (
    continuous_model_from_params,
    guard_settings_from_params,
    kalman_from_params,
    load_params,
    model_from_params,
    operating_point,
    timing_from_params,
)
from sysid.io.paramfile import write_fopdt_params
from sysid.plots.estimates import plot_estimates
from sysid.plots.fopdt import plot_fopdt_fit
from sysid.plots.fusion import plot_fused

__all__ = ['main']

TRANSIENT_S = 10.0


def _say(text: str) -> None:
    print(text, flush=True)


def _progress(label: str) -> Callable[[int, int], None]:
    last = [-1]

    def report(done: int, total: int) -> None:
        step = int(10 * done / max(total, 1))
        if step != last[0]:
            last[0] = step
            print(f'\r  {label}: {done}/{total} samples', end='', file=sys.stderr, flush=True)
            if done >= total:
                print(file=sys.stderr, flush=True)
    return report


def _on_truth(series: dict[str, Series], topic: str) -> np.ndarray:
    truth = series['plant/state']
    return align_by_stamp(truth.stamps, series[topic].stamps, series[topic].values())


def _estimators(out: Path) -> list[NodeSpec]:
    tank = config_path('tank.yaml')
    steady = params_file_for(out, tank, 'kalman', 'kalman_steady', mode='steady_state')
    return [
        NodeSpec('kalman', [tank], outputs=['kalman/estimate']),
        NodeSpec('kalman', [steady], remaps={'__node': 'kalman_steady'},
                 outputs=['kalman_steady/estimate']),
        NodeSpec('observer', [tank], outputs=['observer/estimate']),
    ]


def _rmse_table(truth: np.ndarray, measured: np.ndarray, estimates: dict[str, np.ndarray],
                skip: int) -> dict[str, np.ndarray]:
    raw = np.full(truth.shape[1], np.nan)
    raw[0] = rmse(truth[:, :1], measured[:, None], skip)[0]
    return {'raw measurement': raw,
            **{label: rmse(truth, est, skip) for label, est in estimates.items()}}


def tank(out: Path, domain: int, duration: float, rate: float) -> dict[str, np.ndarray]:
    """Stage 1: run the tank with both Kalman modes and the observer; table and plot."""
    dt = float(load_params(config_path('tank.yaml'), 'plant')['Ts'])
    samples = int(round(duration / dt))
    _say(f'[1/4] water tank: plant, kalman (time-varying, steady-state), observer; '
         f'{duration:g} s simulated at {rate:g}x real time')
    series = run_pipeline(domain, NodeSpec('plant', [config_path('tank.yaml')],
                                           {'real_time_factor': str(rate)}),
                          _estimators(out), samples, out / 'logs' / 'tank',
                          progress=_progress('tank'))
    truth = series['plant/state']
    names = truth.names
    estimates = {'Kalman time-varying': _on_truth(series, 'kalman/estimate'),
                 'Kalman steady-state': _on_truth(series, 'kalman_steady/estimate'),
                 'Luenberger observer': _on_truth(series, 'observer/estimate')}
    measured = _on_truth(series, 'plant/measurement')[:, 0]
    skip = min(int(round(TRANSIENT_S / dt)), samples // 2)
    for heading, start in ((f'over all {samples} samples ({duration:g} s)', 0),
                           (f'after the first {skip * dt:g} s (initial transient left out)',
                            skip)):
        table = _rmse_table(truth.values(), measured, estimates, start)
        _say(f'\nRMSE against the true state {heading}:')
        _say(f'  {"estimate":<22}' + ''.join(f'{n:>14}' for n in names))
        for label, row in table.items():
            cells = ''.join(f'{"-":>14}' if np.isnan(v) else f'{v:>14.5f}' for v in row)
            _say(f'  {label:<22}{cells}')
    plot = plot_estimates(out / 'tank_estimates.png', truth.times(), truth.values(), names,
                          estimates, measured=measured,
                          title='Water tank: true, measured and estimated states')
    _say(f'  plot: {plot}')
    return _rmse_table(truth.values(), measured, estimates, 0)


#: The sensor of the rig that config/tank.yaml's one-topic filter stands for: its level
#: sensor has the ultrasonic one's noise (std 0.1) and its Q per second is the rig's.
SINGLE_SENSOR = 'ultrasonic'
FUSION_SKIP_S = 5.0
FUSION_HISTORY_S = 5.0


def fusion(out: Path, domain: int, duration: float, rate: float) -> dict[str, np.ndarray]:
    """Stage 2: the tank's three sensors fused by a kalman node; RMSE table and plot."""
    config = config_path('tank_fusion.yaml')
    section = load_params(config, 'kalman')
    # A longer history than the file's 1 s: faster than real time on a busy machine, the
    # node's executor may take the 20 Hz sensor's backlog after the other sensors', more
    # than 1 s of stamps late, and drop it; 5 s re-runs it instead (the same estimates).
    section['history_length'] = FUSION_HISTORY_S
    names = [str(name) for name in section['sensors']]
    topics = {name: str(section.get(f'sensors.{name}.topic') or f'plant/{name}')
              for name in names}
    _say(f'\n[2/4] water tank with three sensors on their own topics ({", ".join(names)}), '
         f'fused by a kalman node; {duration:g} s simulated at {rate:g}x real time')
    series = _fusion_run(out, domain, config, topics, duration, rate)
    truth = series['plant/state']
    streams = {name: (series[topics[name]].stamps, series[topics[name]].values())
               for name in names}
    estimates, agreement = _fusion_estimates(section, series, streams, truth.stamps)
    dt = float(section['Ts'])
    skip = min(int(round(FUSION_SKIP_S / dt)), len(truth.stamps) // 2)
    table = {label: np.array([rmse(truth.values()[:, :1], est[:, :1])[0],
                              rmse(truth.values()[:, :1], est[:, :1], skip)[0]])
             for label, est in estimates.items()}
    live = estimates['fused (kalman node)']
    lines = [_fusion_caption(dt, len(truth.stamps), agreement,
                             int(np.count_nonzero(~np.isnan(live[:, 0])))),
             f'  {"estimate":<24}{"all samples":>14}{f"after {skip * dt:g} s":>14}']
    lines += [f'  {label:<24}{row[0]:>14.5f}{row[1]:>14.5f}' for label, row in table.items()]
    _say('\n'.join(lines))
    (out / 'fusion_rmse.txt').write_text('\n'.join(lines) + '\n')
    model = model_from_params(section)
    rows = {name: tuple(model.output_names.index(output) for output in
                        section.get(f'sensors.{name}.outputs') or model.output_names)
            for name in names}
    single = f'one topic ({SINGLE_SENSOR})'
    plot = plot_fused(out / 'fusion_estimates.png', truth.names,
                      {label: (truth.times(), estimates[label])
                       for label in ('fused (kalman node)', single)},
                      (truth.times(), truth.values()),
                      measured_states(model, {name: (*streams[name], rows[name])
                                              for name in names}),
                      title='Water tank, three sensors: true, measured, fused and one-topic '
                            'estimates')
    _say(f'  table: {out / "fusion_rmse.txt"}\n  plot: {plot}')
    return table


def _fusion_run(out: Path, domain: int, config: Path, topics: dict[str, str], duration: float,
                rate: float) -> dict[str, Series]:
    """Run the plant and the fusing kalman node (history FUSION_HISTORY_S); collect all."""
    plant = load_params(config, 'plant')
    samples = int(round(duration / float(plant['Ts'])))
    fused = params_file_for(out, config, 'kalman', history_length=FUSION_HISTORY_S)
    kalman = NodeSpec('kalman', [fused], outputs=['kalman/estimate'],
                      inputs=('plant/input', *topics.values()))
    expected = {topic: -(-samples // int(plant.get(f'sensors.{name}.every') or 1))
                for name, topic in topics.items()}
    return run_pipeline(domain, NodeSpec('plant', [config], {'real_time_factor': str(rate)}),
                        [kalman], samples, out / 'logs' / 'fusion', plant_subscribers=2,
                        progress=_progress('fusion'),
                        source_topics=('plant/input', *topics.values(), 'plant/state'),
                        expected=expected)


def _fusion_estimates(section: dict[str, object], series: dict[str, Series],
                      streams: dict[str, tuple[list[int], np.ndarray]],
                      at: list[int]) -> tuple[dict[str, np.ndarray], float]:
    """Return the live fused estimate, each sensor alone and the one-topic filter at ``at``."""
    inputs = (series['plant/input'].stamps, series['plant/input'].values())
    estimate = series['kalman/estimate']  # re-published after a re-run: the last one counts
    live = align_by_stamp(at, estimate.stamps, estimate.values())
    agreement = float(np.nanmax(np.abs(live - predicted_at(section, streams, inputs, at))))
    estimates = {'fused (kalman node)': live}
    for name, stream in streams.items():
        estimates[f'{name} alone'] = predicted_at({**section, 'sensors': [name]},
                                                  {name: stream}, inputs, at)
    sensor = str(section.get(f'sensors.{SINGLE_SENSOR}.topic') or f'plant/{SINGLE_SENSOR}')
    estimates[f'one topic ({SINGLE_SENSOR})'] = _one_topic_filter(series['plant/input'],
                                                                  series[sensor], at)
    return estimates, agreement


def _fusion_caption(dt: float, samples: int, agreement: float, estimated: int) -> str:
    return (f'Level RMSE against the true level at every plant sample ({1 / dt:g} Hz, '
            f'{samples} samples): the estimate a controller sampling there gets (x(t|t) at a '
            'measurement, else predicted), final values after the re-runs of the late '
            'pressure. "fused" is the live kalman node\'s ~/estimate on '
            f'config/tank_fusion.yaml (history_length {FUSION_HISTORY_S:g} s); each sensor '
            'alone (offline, sysid.estimators.fusion_bag.predicted_at) and the one-topic '
            f'filter of config/tank.yaml on the {SINGLE_SENSOR} topic (offline, '
            'sysid.run_stamped) ran on the same recorded streams. The level is not observable '
            'from the outflow alone. Live node against the offline fused run: max |diff| = '
            f'{agreement:.3g}; estimates at {estimated} of {samples} samples.')


def _one_topic_filter(u: Series, y: Series, at: list[int]) -> np.ndarray:
    """config/tank.yaml's kalman on one sensor's stream, as the one-topic node runs it."""
    single = load_params(config_path('tank.yaml'), 'kalman')
    model = model_from_params(single)
    u0, y0 = operating_point(single, model)
    run = run_stamped(lambda: kalman_from_params(single), timing_from_params(single, model),
                      continuous_model_from_params(single), u.stamps, u.values(), y.stamps,
                      y.values(), guard_settings_from_params(single), u0, y0)
    return align_by_stamp(at, list(run.stamp_ns), run.fields['x_post'])


def identify(out: Path, domain: int, samples: int, rate: float) -> Path:
    """Stage 2: record the FOPDT plant under PRBS and fit T, K, tau from the bag."""
    bag = out / 'fopdt_bag'
    if bag.exists():
        shutil.rmtree(bag)  # the previous demo run's bag; record refuses to overwrite
    plant = load_params(config_path('plant_fopdt.yaml'), 'plant')
    truth = {key: float(plant[f'model.{key}']) for key in ('T', 'K', 'tau')}
    _say(f'\n[3/4] FOPDT plant T={truth["T"]:g} s, K={truth["K"]:g}, tau={truth["tau"]:g} s '
         f'under PRBS, recorded to {bag} '
         f'({samples} samples)')
    record = NodeSpec('record', params={'output': str(bag), 'max_messages': str(3 * samples)},
                      stops_by_itself=True)
    run_pipeline(domain, NodeSpec('plant', [config_path('plant_fopdt.yaml')],
                                  {'real_time_factor': str(rate)}),
                 [record], samples, out / 'logs' / 'record', progress=_progress('record'))
    data = align_io(read_signal(bag, 'plant/input'), read_signal(bag, 'plant/measurement'))
    fit = fit_fopdt(data)
    _say('  identified from the bag (95 % intervals) against the true values:')
    for key in ('T', 'K', 'tau', 'dc_gain'):
        low, high = fit.ci[key]
        true = truth['T'] * truth['K'] if key == 'dc_gain' else truth[key]
        label = 'K*T' if key == 'dc_gain' else key
        _say(f'  {label:<4} {getattr(fit, key):>9.4f}  [{low:.4f}, {high:.4f}]  '
             f'true {true:g}')
    _say(f'  validation fit (NRMSE) {fit.nrmse_validation:.2f} %, prediction errors '
         f'{"white" if fit.whiteness.white else "not white"} '
         f'(Ljung-Box p = {fit.whiteness.p_value:.3f})')
    model_file = write_fopdt_params(out / 'fopdt_identified.yaml', fit, source=str(bag))
    plot = plot_fopdt_fit(fit, data, out / 'fopdt_fit.png')
    _say(f'  params file: {model_file}\n  plot: {plot}')
    return model_file


def compare(out: Path, domain: int, model_file: Path, samples: int,
            rate: float) -> tuple[float, float]:
    """Stage 3: Kalman filters with the true and the identified model on a fresh run."""
    _say(f'\n[4/4] new FOPDT run ({samples} samples, other noise and PRBS seeds): Kalman '
         'filter with the true model beside one with the identified model')
    identified = params_file_for(out, model_file, 'kalman', 'kalman_identified')
    nodes = [NodeSpec('kalman', [config_path('kalman_fopdt.yaml')],
                      outputs=['kalman/estimate']),
             NodeSpec('kalman', [identified], remaps={'__node': 'kalman_identified'},
                 outputs=['kalman_identified/estimate'])]
    plant = NodeSpec('plant', [config_path('plant_fopdt.yaml')],
                     {'real_time_factor': str(rate), 'seed': '11', 'excitation.seed': '5'})
    series = run_pipeline(domain, plant, nodes, samples, out / 'logs' / 'compare',
                          progress=_progress('compare'))
    truth = series['plant/state'].values()[:, :1]
    rmse_true = rmse(truth, _on_truth(series, 'kalman/estimate')[:, :1])[0]
    rmse_identified = rmse(truth, _on_truth(series, 'kalman_identified/estimate')[:, :1])[0]
    measured = _on_truth(series, 'plant/measurement')[:, :1]
    _say(f'  RMSE of x: raw measurement {rmse(truth, measured)[0]:.5f}, Kalman with the true '
         f'model {rmse_true:.5f}, with the identified model {rmse_identified:.5f} '
         f'(ratio {rmse_identified / rmse_true:.3f})')
    return float(rmse_true), float(rmse_identified)


def _domain() -> int:
    given = os.environ.get('ROS_DOMAIN_ID', '')
    return int(given) if given.isdigit() else os.getpid() % 90 + 5


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return 0 on success, 1 with one line on failure."""
    parser = argparse.ArgumentParser(prog='demo', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', type=Path, default=Path('out/demo'),
                        help='folder for plots, bag, params files and logs (default out/demo)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated seconds of the tank run (default 60)')
    parser.add_argument('--rate', type=float, default=50.0,
                        help='real-time factor of the simulations (default 50)')
    parser.add_argument('--fopdt-samples', type=int, default=3000,
                        help='samples of each FOPDT run (default 3000)')
    parser.add_argument('--fusion-duration', type=float, default=12.0,
                        help='simulated seconds of the three-sensor tank run (default 12)')
    parser.add_argument('--fusion-rate', type=float, default=4.0,
                        help='real-time factor of the three-sensor run (default 4: the fusing '
                             'node takes about 200 messages per second then and must keep up)')
    parser.add_argument('--tank-only', action='store_true',
                        help='run stage 1 only (no fusion, recording or identification)')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)  # the venv of a pip install
    domain = _domain()
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    try:
        tank(args.out, domain, args.duration, args.rate)
        if not args.tank_only:
            fusion(args.out, domain, args.fusion_duration, args.fusion_rate)
            model_file = identify(args.out, domain, args.fopdt_samples, args.rate)
            compare(args.out, domain, model_file, args.fopdt_samples, args.rate)
    except (SysidError, RuntimeError) as err:
        print(f'demo: error: {err}', file=sys.stderr)
        return 1
    _say(f'\ndone in {time.monotonic() - started:.1f} s; results in {args.out.resolve()}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
