"""
``ros2 param load NODE dump.yaml`` of the node's own dump restores it (issue 22 item 7).

ros2param's load (Jazzy: ros2param.api.load_parameter_file, rclpy's
AsyncParameterClient.load_parameter_file) reads the file with yaml.safe_load, turns each
value back into text with str() and guesses its type again (rclpy.parameter.
get_parameter_value, YAML 1.1): a list holding 1e-07 then arrives as the string
'[0.0001, 0.0, 0.0, 1e-07]', the double 1e-06 as the string '1e-06', and an unset
parameter (null in the dump) as the string 'None'; then it calls set_parameters once with
every parameter of the file. This test sends exactly that request to a running kalman node
and checks that every parameter is taken and the node then reports the loaded values.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
import yaml

from node_support import config_file, Graph


def _dump(graph: Graph, node: str) -> dict[str, Any]:
    """What `ros2 param dump NODE` prints, through the same two parameter services."""
    names = sorted(graph.call(ListParameters, f'{node}/list_parameters',
                              ListParameters.Request()).result.names)
    values = graph.call(GetParameters, f'{node}/get_parameters',
                        GetParameters.Request(names=names)).values
    section: dict[str, Any] = {}
    for name, value in zip(names, values):
        where = section
        parts = name.split('.')
        while len(parts) > 1:
            where = where.setdefault(parts.pop(0), {})
        where[parts[0]] = parameter_value_to_python(value)
    return {node: {'ros__parameters': section}}


def _load(graph: Graph, node: str, path: Path) -> dict[str, Any]:
    """Send what `ros2 param load NODE PATH` sends; return each parameter's result."""
    parameters = list(parameter_dict_from_yaml_file(str(path), True).values())
    response = graph.call(SetParameters, f'{node}/set_parameters',
                          SetParameters.Request(parameters=parameters))
    return {p.name: r for p, r in zip(parameters, response.results)}


def test_param_load_of_the_nodes_own_dump(graph: Graph, tmp_path: Path) -> None:
    graph.start('kalman', 'kalman', '--params-file', str(config_file('tank.yaml')))
    dump = _dump(graph, '/kalman')
    params = dump['/kalman']['ros__parameters']
    assert params['model']['G'] is None and params['gating']['false_alarm'] == 1e-6
    params['noise']['Q'] = [2e-4, 0.0, 0.0, 1e-7]
    params['x0'] = [0.5, 0.0]
    params['P0'] = [2.0, 0.0, 0.0, 1e-4]
    path = tmp_path / 'dump.yaml'
    path.write_text(yaml.dump(dump, default_flow_style=False))  # as ros2param dump writes it
    sent = {p.name: p.value for p in parameter_dict_from_yaml_file(str(path), True).values()}
    # what makes this a test of ros2cli's forms: strings where doubles and nulls were
    assert sent['noise.Q'].type == ParameterType.PARAMETER_STRING
    assert sent['noise.Q'].string_value == '[0.0002, 0.0, 0.0, 1e-07]'
    assert sent['gating.false_alarm'].string_value == '1e-06'
    assert sent['model.G'].string_value == 'None'
    results = _load(graph, '/kalman', path)
    failed = {name: result.reason for name, result in results.items() if not result.successful}
    assert failed == {}, {k: v for k, v in failed.items() if "read-only" not in v}
    assert _dump(graph, '/kalman') == dump
    assert 'error' not in graph.log('kalman')


def test_param_load_still_refuses_real_changes_of_read_only_and_unset(graph: Graph,
                                                                      tmp_path: Path) -> None:
    graph.start('kalman', 'kalman', '--params-file', str(config_file('tank.yaml')))
    path = tmp_path / 'change.yaml'
    path.write_text(yaml.dump({'/kalman': {'ros__parameters': {
        'Ts': 0.2, 'x0': None, 'noise': {'R': [1e-05]}}}}, default_flow_style=False))
    results = _load(graph, '/kalman', path)
    assert results['Ts'].reason == 'Trying to set a read-only parameter: Ts.'
    assert not results['x0'].successful  # set in tank.yaml: null cannot unset it
    assert results['noise.R'].successful  # sent as the string '[1e-05]'
    values = graph.call(GetParameters, '/kalman/get_parameters',
                        GetParameters.Request(names=['Ts', 'noise.R', 'x0'])).values
    assert [parameter_value_to_python(v) for v in values] == [0.1, [1e-05], [0.0, 0.0]]
