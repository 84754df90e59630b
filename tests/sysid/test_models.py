"""Tests of sysid.models: ZOH, input delays, exact FOPDT sampling, shape errors; import hygiene."""
from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

import control
import numpy as np
import pytest

from sysid.errors import ConfigError, DimensionError
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel, observability_rank, require_observable
from sysid.models.transfer import transfer_function_model
from sysid.sim.plant import simulate

from support import REPO

MSD = dict(A=[[0.0, 1.0], [-1.0, -1.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]])


def test_zoh_matches_python_control() -> None:
    model = LinearModel.from_matrices(**MSD).discretize(0.1)
    ref = control.c2d(control.ss(MSD['A'], MSD['B'], MSD['C'], 0), 0.1, method='zoh')
    # Same library call underneath: equal to round-off.
    np.testing.assert_allclose(model.A, ref.A, rtol=0, atol=1e-14)
    np.testing.assert_allclose(model.B, ref.B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(model.C, ref.C, rtol=0, atol=0)
    assert model.dt == 0.1 and model.is_discrete
    # Closed form of e^(A dt) for a check independent of python-control: A^2 = -A - I.
    assert model.A[0, 0] == pytest.approx(np.exp(-0.05) * (np.cos(0.0866025) + np.sin(
        0.0866025) / np.sqrt(3)), rel=1e-6)


def test_with_input_delay_shapes_and_step_through_delay() -> None:
    base = LinearModel.from_matrices(**MSD).discretize(0.1)
    delayed = base.with_input_delay(3)
    assert delayed.A.shape == (5, 5) and delayed.B.shape == (5, 1)
    assert delayed.C.shape == (1, 5) and delayed.G.shape == (5, 2)
    assert delayed.delay_states == 3 and delayed.plant_order == 2
    np.testing.assert_array_equal(delayed.G[2:], 0.0)
    u = np.ones((40, 1))
    y_base = simulate(base, u, np.zeros((2, 2)), [[0.0]]).y
    y_delayed = simulate(delayed, u, np.zeros((2, 2)), [[0.0]]).y
    np.testing.assert_array_equal(y_delayed[:3], 0.0)
    # The same arithmetic happens three samples later, so the outputs agree to round-off.
    np.testing.assert_allclose(y_delayed[3:], y_base[:-3], rtol=0, atol=1e-14)
    assert y_base[10, 0] > 0.0


@pytest.mark.parametrize('tau, taps', [(3.0, 30), (0.25, 3), (0.0, 0), (0.05, 1)])
def test_fopdt_step_equals_continuous_response(tau: float, taps: int) -> None:
    T, K, dt = 5.0, 2.0, 0.1
    model = first_order_plus_dead_time(T, K, tau, dt)
    assert model.n == 1 + taps and model.delay_states == taps
    N = 200
    y = simulate(model, np.ones((N, 1)), [[0.0]], [[0.0]]).y[:, 0]
    t = np.arange(N) * dt
    exact = np.where(t >= tau - 1e-12, K * T * (1.0 - np.exp(-(t - tau) / T)), 0.0)
    # Exact ZOH sampling: only round-off of ~200 multiply-adds separates the two.
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-11)


def test_fopdt_dc_gain_is_k_times_t() -> None:
    model = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)
    dc = model.C @ np.linalg.solve(np.eye(model.n) - model.A, model.B)
    assert dc[0, 0] == pytest.approx(10.0, rel=1e-12)


@pytest.mark.parametrize('kwargs, match', [
    (dict(A=[1.0, 2.0, 3.0], B=[[1.0]], C=[[1.0]]), r'model\.A must be square'),
    (dict(A=np.eye(2), B=[[1.0], [0.0], [0.0]], C=[[1.0, 0.0]]),
     r'model\.B must have shape \(2, 1\)'),
    (dict(A=np.eye(2), B=[[1.0], [0.0]], C=[[1.0, 0.0, 0.0]]), r'model\.C must have'),
    (dict(A=np.eye(2), B=[[1.0], [0.0]], C=[[1.0, 0.0]], D=[[1.0, 2.0]]),
     r'model\.D must have shape \(1, 1\)'),
    (dict(A=np.eye(2), B=[[1.0], [0.0]], C=[[1.0, 0.0]], G=[[1.0]]), r'model\.G must have'),
])
def test_from_matrices_dimension_errors_name_the_matrix(kwargs: dict, match: str) -> None:
    with pytest.raises(DimensionError, match=match):
        LinearModel.from_matrices(prefix='model.', **kwargs)


def test_import_sysid_does_not_import_rclpy() -> None:
    # Every module of sysid (but the two __main__ modules, which run the CLI).
    code = ('import importlib, pkgutil, sys, sysid\n'
            'for info in pkgutil.walk_packages(sysid.__path__, "sysid."):\n'
            '    if not info.name.endswith("__main__"):\n'
            '        importlib.import_module(info.name)\n'
            'bad = sorted(m for m in sys.modules\n'
            '             if m.split(".")[0] in ("rclpy", "estimation_nodes"))\n'
            'print(sysid.__file__)\nprint(bad)\n')
    # A fresh interpreter started in the repo root, so `-c` puts the working tree (not an
    # installed copy) first on sys.path; -E -s keep PYTHONPATH and user site-packages out.
    done = subprocess.run([sys.executable, '-E', '-s', '-c', code], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    where, bad = done.stdout.splitlines()
    assert Path(where).resolve().is_relative_to(REPO / 'sysid')
    assert bad == '[]'


def test_observability_matrix_and_rank_test_of_the_tank() -> None:
    tank = LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)
    np.testing.assert_allclose(tank.observability_matrix(), [[1.0, 0.0], [1.0, -1.0]],
                               atol=1e-15)
    assert tank.is_observable()
    blind = LinearModel.from_matrices(tank.A, tank.B, [[0.0, 1.0]], dt=0.1)
    assert observability_rank(blind.A, blind.C) == 1 and not blind.is_observable()
    with pytest.raises(ConfigError, match=r'rank 1 < n = 2, so the observer cannot'):
        require_observable(blind.A, blind.C, 'observer')


def test_transfer_function_model_matches_the_first_order_model() -> None:
    """K*T/(T s + 1) with T = 5, K = 2, discretized, equals the FOPDT model without delay."""
    model = transfer_function_model([10.0], [5.0, 1.0]).discretize(0.1)
    fopdt = first_order_plus_dead_time(5.0, 2.0, 0.0, 0.1)
    u = np.ones(50)
    np.testing.assert_allclose(simulate(model, u, [[0.0]], [[0.0]]).y,
                               simulate(fopdt, u, [[0.0]], [[0.0]]).y, atol=1e-12)
    with pytest.raises(ConfigError, match='improper'):
        transfer_function_model([1.0, 2.0, 3.0], [1.0, 1.0])
    with pytest.raises(ConfigError, match='den must start with a non-zero'):
        transfer_function_model([1.0], [0.0, 1.0])


def test_sysid_modules_have_no_import_cycles() -> None:
    # The module graph of sysid from its import statements (module level and deferred).
    graph: dict[str, set[str]] = {}
    for path in (REPO / 'sysid').rglob('*.py'):
        parts = path.relative_to(REPO).with_suffix('').parts
        name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
        imports: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and \
                    node.module.startswith('sysid'):
                imports.add(node.module)
            elif isinstance(node, ast.Import):
                imports.update(a.name for a in node.names if a.name.startswith('sysid'))
        graph[name] = imports - {name}
    # Packages import their modules to re-export them; only module-to-module edges count.
    packages = {name for name in graph if (REPO / name.replace('.', '/')).is_dir()}
    edges = {m: {d for d in deps if d in graph and d not in packages}
             for m, deps in graph.items() if m not in packages}
    state: dict[str, int] = {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for dep in sorted(edges.get(module, ())):
            assert state.get(dep) != 1, f'import cycle: {" -> ".join([*path, module, dep])}'
            if dep not in state:
                visit(dep, [*path, module])
        state[module] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module, [])
