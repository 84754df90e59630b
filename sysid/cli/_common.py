"""Helpers shared by the toolbox subcommands: the data options and reading them from a bag."""
from __future__ import annotations

import argparse
import json
import math
from typing import Any

from sysid.bag.signals import parse_topic_spec, read_signal
from sysid.cli._datafile import add_file_arguments, file_options, is_file_input
from sysid.errors import ConfigError
from sysid.ident.data import align_io, IOData

__all__ = ['DEFAULT_INPUT', 'DEFAULT_OUTPUT', 'add_data_arguments', 'at_model_dt', 'dump_json',
           'read_io']

#: Relative difference up to which a model's Ts and the data's dt (times a whole factor)
#: count as equal: stamps in whole nanoseconds round a median step by about 1e-9 s.
_DT_RTOL = 1e-6

DEFAULT_INPUT = 'plant/input'
DEFAULT_OUTPUT = 'plant/measurement'


def add_data_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --input, --output, --dt and the data-file options (LVM, TDMS, CSV, MAT)."""
    parser.add_argument('--input', default=DEFAULT_INPUT, metavar='TOPIC[:NAME]',
                        help='input topic and signal name (default: %(default)s)')
    parser.add_argument('--output', default=DEFAULT_OUTPUT, metavar='TOPIC[:NAME]',
                        help='measured output topic and signal name (default: %(default)s)')
    parser.add_argument('--dt', type=float, metavar='S',
                        help='sample period [s] (default: the median step of the output '
                             'stamps)')
    add_file_arguments(parser, dt=False)


def _topic(spec: str, what: str) -> tuple[str, tuple[str, ...] | None]:
    topic, names = parse_topic_spec(spec)
    if names is not None and len(names) != 1:
        raise ConfigError(f'--{what} must name one signal (TOPIC:NAME); got {spec!r}')
    return topic, names


def read_io(bag: str, args: argparse.Namespace) -> tuple[IOData, str]:
    """Read and align the input and output of a bag; return the data and a source line."""
    u_topic, u_names = _topic(args.input, 'input')
    y_topic, y_names = _topic(args.output, 'output')
    options = file_options(args) if is_file_input(bag, args) else None
    u_sig = read_signal(bag, u_topic, u_names, options)
    y_sig = read_signal(bag, y_topic, y_names, options)
    data = align_io(u_sig, y_sig, args.dt)
    data = data.longest_stretch() if data.gaps else data
    source = f'bag {bag}, input {u_sig.topic}:{data.input_name}, output ' \
             f'{y_sig.topic}:{data.output_name}'
    return data, source


#: Fewest samples a record downsampled to a model's Ts may keep (the anti-alias filter and
#: the initial-state fit need some; 0 gave a NaN table, a huge factor a LinAlgError).
MIN_DOWNSAMPLED = 10


def at_model_dt(data: IOData, model_dt: float | None,
                model: str) -> tuple[IOData, str | None]:
    """
    Return the data on the sample grid of a model, with a note when they were resampled.

    A model runs one step per sample of its Ts: data sampled faster by a whole factor are
    downsampled to it (anti-alias filtered, as ``sysid fit --downsample`` does); data at
    another rate are refused, since running the model on them would be silently wrong.
    """
    if model_dt is None or abs(model_dt - data.dt) <= _DT_RTOL * data.dt:
        return data, None
    ratio = model_dt / data.dt
    factor = round(ratio)
    if ratio < 1 - _DT_RTOL:
        raise ConfigError(f'model file {model} has Ts = {model_dt:g} s, shorter than the '
                          f"data's dt = {data.dt:g} s: the data cannot be upsampled to it; "
                          'compare on data recorded at its Ts')
    if abs(ratio - factor) > _DT_RTOL * ratio:
        raise ConfigError(f'model file {model} has Ts = {model_dt:g} s, not a whole multiple '
                          f"of the data's dt = {data.dt:g} s (ratio {ratio:.6g}); compare on "
                          'data sampled at its Ts or a whole fraction of it')
    if data.N // factor < MIN_DOWNSAMPLED:
        raise ConfigError(f'model file {model} has Ts = {model_dt:g} s, {factor} x the data\'s '
                          f'dt = {data.dt:g} s: downsampled to it, the {data.N} samples leave '
                          f'{data.N // factor}, fewer than {MIN_DOWNSAMPLED}; compare on a '
                          'longer record')
    from sysid.ident.preprocess import downsample, prepare
    resampled = downsample(prepare(data), factor).data
    return resampled, (f'note: model {model}: Ts = {model_dt:g} s is {factor} x the data\'s '
                       f'dt = {data.dt:g} s; the data are downsampled by {factor} '
                       f'(anti-alias filtered) to {resampled.N} samples')


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def dump_json(value: Any) -> str:
    """JSON text with NaN and inf written as null (JSON has neither)."""
    return json.dumps(_clean(value), indent=2)
