"""
Users' nonlinear models (issue 25, item 11): only an installed entry point of the group
``estimation_nodes.models`` or a module file named by its path, never any importable
``module:function``; the factory's result must be a NonlinearModel.
"""
from __future__ import annotations

import builtins
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.io.nonlinear import nonlinear_model_from_params
from sysid.models.tanks import ENTRY_POINT_GROUP, model_factory

LEAKY = ('import numpy as np\n'
         'from sysid.models.nonlinear import NonlinearModel\n'
         'def leaky(params):\n'
         '    a = params["a"]\n'
         '    return NonlinearModel(f=lambda x, u: np.array([-a * x[0] ** 3 + u[0]]),\n'
         '                          h=lambda x, u: x.copy(), n=1, m=1, p=1, dt=params["dt"])\n'
         'def not_a_model(params):\n'
         '    return {"n": 1}\n'
         'def broken(params):\n'
         '    return params["missing"]\n'
         'NOT_A_FUNCTION = 3\n')

#: The issue's examples: importable callables that must never be imported or called.
FORBIDDEN = ('this:d', 'subprocess:run', 'builtins:input', 'sys:exit', 'os:system',
             'builtins:exec', "__import__('os'):system", 'sysid.models.tanks:tank_model')


@pytest.fixture()
def calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Record any call of the dangerous functions instead of making it."""
    made: list[str] = []

    def recorder(name: str) -> Any:
        return lambda *args, **kwargs: made.append(name)
    monkeypatch.setattr(os, 'system', recorder('os.system'))
    monkeypatch.setattr(subprocess, 'run', recorder('subprocess.run'))
    monkeypatch.setattr(builtins, 'input', recorder('input'))
    monkeypatch.setattr(sys, 'exit', recorder('sys.exit'))
    return made


@pytest.mark.parametrize('spec', FORBIDDEN)
def test_a_module_function_is_refused_before_anything_runs(spec: str, calls: list[str]) -> None:
    with pytest.raises(ConfigError) as err:
        model_factory(f'entry:{spec}')
    message = str(err.value)
    assert '\n' not in message and repr(spec) in message
    assert ENTRY_POINT_GROUP in message and 'PATH.py:FUNCTION' in message
    assert calls == []


def test_a_module_on_the_path_is_not_imported(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    marker = tmp_path / 'imported'
    (tmp_path / 'side_effect_mod.py').write_text(
        f'open({str(marker)!r}, "w").close()\ndef f(params):\n    return None\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError, match='neither'):
        model_factory('entry:side_effect_mod:f')
    assert not marker.exists() and 'side_effect_mod' not in sys.modules


def test_a_params_file_entry_point_is_refused_the_same_way(calls: list[str]) -> None:
    params = {'Ts': 0.1, 'model.type': 'entry', 'model.entry_point': 'os:system'}
    with pytest.raises(ConfigError, match="model.entry_point 'os:system'"):
        nonlinear_model_from_params(params)
    assert calls == []


def test_a_module_file_named_by_its_path_is_loaded(tmp_path: Path) -> None:
    path = tmp_path / 'my_plant.py'
    path.write_text(LEAKY)
    model = model_factory(f'entry:{path}:leaky')({'dt': 0.1, 'a': 2.0})
    assert model.step(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(0.1, rel=1e-3)
    params = {'Ts': 0.1, 'model.type': 'entry', 'model.entry_point': f'{path}:leaky',
              'model.parameter_names': ['a'], 'model.parameter_values': [2.0]}
    assert nonlinear_model_from_params(params).n == 1


@pytest.mark.parametrize(('name', 'match'), [
    ('NOT_A_FUNCTION', 'has no function'), ('nowhere', 'has no function'),
    ('not_a_model', 'must return a NonlinearModel; got dict'),
    ('broken', "calling its factory failed: KeyError: 'missing'")])
def test_a_module_file_with_a_wrong_function_is_one_line(tmp_path: Path, name: str,
                                                         match: str) -> None:
    path = tmp_path / 'my_plant.py'
    path.write_text(LEAKY)
    with pytest.raises(ConfigError, match=match) as err:
        model_factory(f'entry:{path}:{name}')({'dt': 0.1, 'a': 2.0})
    assert '\n' not in str(err.value)


@pytest.mark.parametrize(('text', 'match'), [
    ('def f(:\n', 'SyntaxError'), ('raise RuntimeError("boom")\n', 'RuntimeError: boom'),
    (None, 'no such file')])
def test_a_module_file_that_cannot_load_is_one_line(tmp_path: Path, text: str | None,
                                                    match: str) -> None:
    path = tmp_path / 'bad_plant.py'
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError, match=match) as err:
        model_factory(f'entry:{path}:f')
    assert '\n' not in str(err.value)


def test_a_fifo_is_not_a_module_file(tmp_path: Path) -> None:
    fifo = tmp_path / 'plant.py'
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match='FIFO'):
        model_factory(f'entry:{fifo}:f')


def _install_entry_point(site: Path, name: str, target: str) -> None:
    """Make a distribution on ``site`` (a folder on sys.path) that registers ``name``."""
    info = site / 'user_models-1.0.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: user-models\nVersion: 1.0\n')
    (info / 'entry_points.txt').write_text(f'[{ENTRY_POINT_GROUP}]\n{name} = {target}\n')


def test_an_installed_entry_point_is_loaded_by_its_name(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / 'user_models_pkg.py').write_text(LEAKY)
    _install_entry_point(tmp_path, 'leaky_tank', 'user_models_pkg:leaky')
    monkeypatch.syspath_prepend(str(tmp_path))
    model = model_factory('entry:leaky_tank')({'dt': 0.1, 'a': 2.0})
    assert model.n == 1
    with pytest.raises(ConfigError, match="no entry point 'other' in group") as err:
        model_factory('entry:other')
    assert 'leaky_tank' in str(err.value)  # the installed names are listed
