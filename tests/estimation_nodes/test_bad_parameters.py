"""
Each bad parameter stops a real node at start: exit code 2 and one line naming it.

Most cases call the node's main() in this process with the command line ros2 run would
pass (the same rclpy init, parameter parsing and node construction, without paying the
interpreter start-up for each case); a sample of them runs the installed executables.
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib
from pathlib import Path

import pytest

from node_support import config_file, run_node


@dataclass
class Result:
    """What a node run left: exit code and standard error."""

    returncode: int
    stderr: str


@pytest.fixture
def in_process(capfd: pytest.CaptureFixture[str]):  # type: ignore[no-untyped-def]
    """Run a node's main() here with --ros-args; return its exit code and stderr."""
    def run(node: str, *ros_args: str) -> Result:
        main = importlib.import_module(f'estimation_nodes.{node}').main
        capfd.readouterr()
        code = main([node, '--ros-args', *ros_args])
        return Result(code, capfd.readouterr().err)
    return run

BAD_MODEL = [
    ('model.A:=[0.0, 1.0, 2.0]', 'model.A must be square'),
    ('model.B:=[1.0, 2.0, 3.0]', 'model.B must have rows = 2'),
    ('model.C:=[1.0, 0.0, 0.0]', 'model.C must have columns = 2'),
    ('model.D:=[1.0, 2.0]', 'model.D must have shape (1, 1)'),
    ('model.A:=[0.0, .nan, 0.0, 0.0]', 'model.A has non-finite entries'),
    ('model.B:=[.inf, 0.0]', 'model.B has non-finite entries'),
    ('Ts:=0.0', 'Ts must be > 0 s'),
    ('Ts:=-0.1', 'Parameter Ts out of range'),
    ('model.state_names:=[level]', 'model.state_names must list 2 names'),
    ('model.type:=spline', 'model.type must be one of state_space, fopdt'),
    ('typo_param:=1.0', "unknown parameter 'typo_param'"),
    ('model.output_names:=[y]', 'quote the names'),
    ('model.input_delay:=.nan', 'Parameter model.input_delay out of range'),
    ('model.A:=abc', 'model.A must be a list of numbers'),
]

BAD_KALMAN = [
    ('noise.Q:=[1.0, 0.5, 0.0, 1.0]', 'noise.Q must be symmetric'),
    ('noise.Q:=[-1.0, 0.0, 0.0, 1.0]', 'noise.Q must be positive semi-definite'),
    ('noise.Q:=[1.0, 0.0, 0.0]', 'noise.Q must have shape (2, 2)'),
    ('noise.R:=[0.0]', 'noise.R must be positive definite'),
    ('noise.R:=[-0.01]', 'noise.R must be positive definite'),
    ('model.C:=[0.0, 1.0]', 'not observable'),
    ('mode:=adaptive', 'mode must be'),
    ('P0:=[1.0, 0.0, 0.0]', 'P0 must have shape (2, 2)'),
    ('x0:=[1.0, 2.0, 3.0]', 'x0 must have 2 entries'),
    ('P0:=5.0', 'P0 must be a list of numbers; got 5.0'),
]

BAD_OBSERVER = [
    (('design:=poles', 'poles_real:=[-1.0, -2.0, -3.0]'), 'poles must list exactly 2 poles'),
    (('design:=poles', 'poles_real:=[-1.0, 0.5]'), 'poles must be stable'),
    (('design:=poles', 'poles_real:=[-1.0, -1.0]', 'poles_imag:=[1.0, 0.5]'),
     'conjugate'),
    (('Tr:=0.0',), 'Tr must be'),
    (('Tr:=abc',), 'Tr must be a number'),
    (('design:=poles', 'poles_real:=-2.0'), 'poles_real must be a list of numbers'),
    (('model.C:=[0.0, 1.0]',), 'not observable'),
]


def _assert_refused(result: object, node: str, expected: str) -> None:
    stderr = result.stderr.strip().splitlines()  # type: ignore[attr-defined]
    assert result.returncode == 2, (result.returncode, result.stderr)  # type: ignore
    assert 'Traceback' not in result.stderr, result.stderr  # type: ignore[attr-defined]
    errors = [line for line in stderr if line.startswith(f'{node}: error:')]
    assert len(errors) == 1 and len(stderr) == 1, stderr
    assert expected in errors[0], errors[0]


@pytest.mark.parametrize('node', ['plant', 'kalman', 'observer'])
@pytest.mark.parametrize(('override', 'expected'), BAD_MODEL)
def test_bad_model_parameter_stops_each_node(ros_domain: int, in_process, node: str,
                                             override: str, expected: str) -> None:
    result = in_process(node, '--params-file', str(config_file(f'{node}.yaml')), '-p', override)
    _assert_refused(result, node, expected)


@pytest.mark.parametrize(('override', 'expected'), BAD_KALMAN)
def test_bad_kalman_parameter(ros_domain: int, in_process, override: str,
                              expected: str) -> None:
    result = in_process('kalman', '--params-file', str(config_file('kalman.yaml')),
                        '-p', override)
    _assert_refused(result, 'kalman', expected)


@pytest.mark.parametrize(('overrides', 'expected'), BAD_OBSERVER)
def test_bad_observer_parameter(ros_domain: int, in_process, overrides: tuple[str, ...],
                                expected: str) -> None:
    args = [a for o in overrides for a in ('-p', o)]
    result = in_process('observer', '--params-file', str(config_file('observer.yaml')), *args)
    _assert_refused(result, 'observer', expected)


@pytest.mark.parametrize(('node', 'override', 'expected'), [
    ('kalman', 'noise.R:=[0.0]', 'noise.R must be positive definite'),
    ('observer', 'model.A:=[0.0, 1.0, 2.0]', 'model.A must be square'),
    ('plant', 'Ts:=0.0', 'Ts must be > 0 s'),
])
def test_installed_executables_refuse_bad_parameters(ros_domain: int, node: str, override: str,
                                                     expected: str) -> None:
    result = run_node(node, '--params-file', str(config_file(f'{node}.yaml')), '-p', override)
    _assert_refused(result, node, expected)


@pytest.mark.parametrize(('override', 'expected'), [
    ('model.T:=abc', 'model.T must be a number'),
    ('model.tau:=[3.0]', 'model.tau must be a number'),
    ('model.K:=true', 'model.K must be a number'),
])
def test_bad_fopdt_parameter(ros_domain: int, in_process, override: str, expected: str) -> None:
    result = in_process('kalman', '--params-file', str(config_file('kalman_fopdt.yaml')),
                        '-p', override)
    _assert_refused(result, 'kalman', expected)


@pytest.mark.parametrize(('node', 'override', 'expected'), [
    ('record', 'flush_period:=0.0', 'flush_period must be > 0 s'),
    ('record', 'max_messages:=-1', 'Parameter max_messages out of range'),
    ('record', 'max_duration:=abc', 'max_duration must be a number'),
    ('record', 'topics:=[1, 2]', 'topics must be a list of strings'),
    ('record', 'typo:=1.0', "unknown parameter 'typo' for node 'record'"),
    ('replay', 'rate:=0.0', 'rate must be > 0'),
    ('replay', 'wait_for_subscribers:=1.5', 'wait_for_subscribers must be an integer'),
    ('replay', 'wait_timeout:=-1.0', 'Parameter wait_timeout out of range'),
])
def test_bad_record_and_replay_parameters(ros_domain: int, in_process, tmp_path: Path,
                                          node: str, override: str, expected: str) -> None:
    given = ['-p', f'output:={tmp_path / "bag"}'] if node == 'record' else \
        ['-p', f'bag:={tmp_path / "bag"}']
    result = in_process(node, *given, '-p', override)
    _assert_refused(result, node, expected)
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize(('override', 'expected'), [
    ('real_time_factor:=1e-300', 'take 1e+299 s of wall-clock time, more than a day'),
    ('Ts:=1e300', 'Ts must be in [1e-09, 1e+09] s; got 1e+300'),
])
def test_plant_refuses_a_timing_it_cannot_keep(ros_domain: int, in_process, override: str,
                                                expected: str) -> None:
    # Issue 25, items 14 and 15: real_time_factor 1e-300 waited forever in silence.
    result = in_process('plant', '--params-file', str(config_file('plant.yaml')), '-p', override)
    _assert_refused(result, 'plant', expected)


def test_plant_accepts_zero_measurement_noise_but_not_negative(ros_domain: int) -> None:
    result = run_node('plant', '--params-file', str(config_file('plant.yaml')),
                      '-p', 'noise.R:=[-1.0]')
    _assert_refused(result, 'plant', 'noise.R must be positive semi-definite')
    result = run_node('plant', '--params-file', str(config_file('plant.yaml')),
                      '-p', 'noise.R:=[0.0]', '-p', 'samples:=3', '-p', 'real_time_factor:=50.0')
    assert result.returncode == 0, result.stderr


def test_unreadable_or_mixed_type_params_file(ros_domain: int, tmp_path: Path) -> None:
    result = run_node('kalman', '--params-file', str(tmp_path / 'missing.yaml'))
    _assert_refused(result, 'kalman', f'params file {tmp_path / "missing.yaml"}: no such file')
    mixed = tmp_path / 'mixed.yaml'
    mixed.write_text('kalman:\n  ros__parameters:\n    model:\n      A: [0, -10.0, 0, 0]\n')
    result = run_node('kalman', '--params-file', str(mixed))
    _assert_refused(result, 'kalman', 'model.A mixes integers and decimals')
