"""
The package installs the way colcon installs an ament_python package, so that on a full
ROS 2 install `ros2 run estimation_nodes kalman --ros-args --params-file ...` finds it.
"""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest
import yaml

from estimation_nodes import params as tables

from node_support import node_executable
from support import REPO

EXECUTABLES = ('plant', 'kalman', 'observer', 'record', 'replay', 'sysid', 'demo')
INDEX_MARKER = Path('share', 'ament_index', 'resource_index', 'packages', 'estimation_nodes')
NODE_TABLES = {'plant': tables.PLANT, 'kalman': tables.KALMAN, 'observer': tables.OBSERVER,
               'rls': tables.RLS}


@pytest.fixture(scope='module')
def colcon_style_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run the commands colcon runs for ament_python (setup.py build + install --prefix)."""
    root = tmp_path_factory.mktemp('colcon')
    prefix = root / 'install'
    subprocess.run([sys.executable, 'setup.py', '--quiet', 'build', '--build-base',
                    str(root / 'build'), 'install', '--prefix', str(prefix),
                    '--single-version-externally-managed', '--record',
                    str(root / 'record.txt')], cwd=REPO, check=True, capture_output=True)
    return prefix


def test_install_layout_is_what_ros2_run_expects(colcon_style_install: Path) -> None:
    prefix = colcon_style_install
    for name in EXECUTABLES:
        exe = prefix / 'lib' / 'estimation_nodes' / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'estimation_nodes'
    assert marker.is_file()
    share = prefix / 'share' / 'estimation_nodes'
    assert (share / 'package.xml').is_file()
    assert {p.name for p in (share / 'config').glob('*.yaml')} == \
        {p.name for p in (REPO / 'config').glob('*.yaml')}
    assert (share / 'launch' / 'estimation.launch.py').is_file()


def _indexed_prefix() -> Path:
    """The first prefix of AMENT_PREFIX_PATH whose ament index names the package."""
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if (Path(entry) / INDEX_MARKER).is_file():
            return Path(entry)
    pytest.fail(f'no prefix of AMENT_PREFIX_PATH={os.environ.get("AMENT_PREFIX_PATH")!r} '
                'holds the package: install it first (make install, or colcon build)')


def test_ament_index_finds_the_installed_package() -> None:
    # The venv (make install) or a colcon workspace's install/estimation_nodes: wherever
    # AMENT_PREFIX_PATH leads, as ros2 run finds it.
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    prefix = _indexed_prefix()
    assert Path(get_package_prefix('estimation_nodes')) == prefix
    assert node_executable('kalman') == prefix / 'lib' / 'estimation_nodes' / 'kalman'
    share = Path(get_package_share_directory('estimation_nodes'))
    assert share == prefix / 'share' / 'estimation_nodes'
    assert (share / 'config' / 'tank.yaml').is_file()


def test_the_packaging_tests_pass_in_a_colcon_workspace(colcon_style_install: Path) -> None:
    # colcon test runs these tests with the workspace's install/ first on AMENT_PREFIX_PATH
    # and with the interpreter of the ROS install (not the venv of make install).
    env = dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(
        [str(colcon_style_install), os.environ.get('AMENT_PREFIX_PATH', sys.prefix)]))
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           f'{Path(__file__)}::test_ament_index_finds_the_installed_package'],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_package_xml_is_format_3_ament_python() -> None:
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'estimation_nodes'
    assert root.find('export').findtext('build_type') == 'ament_python'
    depends = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'sensor_msgs', 'diagnostic_msgs'} <= depends


@pytest.mark.parametrize('config', sorted(p.name for p in (REPO / 'config').glob('*.yaml')))
def test_every_key_of_the_shipped_configs_is_declared_by_its_node(config: str) -> None:
    from sysid.io.config import flatten
    document = yaml.safe_load((REPO / 'config' / config).read_text())
    for node, section in document.items():
        keys = set(flatten(section['ros__parameters']))
        if node == '/**':  # shared: every key is some node's (the others ignore it)
            declared = {spec.name for table in NODE_TABLES.values() for spec in table}
        else:
            declared = {spec.name for spec in NODE_TABLES[node]}
            # sensors.NAME.* are declared for each name of sensors (issue 23)
            per_sensor = tables.plant_sensor_specs if node == 'plant' else tables.sensor_specs
            declared |= {spec.name for name in section['ros__parameters'].get('sensors', ())
                         for spec in per_sensor(name)}
        assert keys <= declared, (node, keys - declared)


def test_launch_file_describes_the_three_nodes() -> None:
    if importlib.util.find_spec('launch_ros') is None:
        pytest.skip('launch_ros is not installed (it comes with a full ROS 2 install, not '
                    'from PyPI); the launch file is checked there')
    spec = importlib.util.spec_from_file_location('estimation_launch',
                                                  REPO / 'launch' / 'estimation.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.generate_launch_description().entities


def test_installed_sysid_executable(shared_bags: Path, tmp_path: Path) -> None:
    exe = node_executable('sysid')
    done = subprocess.run([str(exe), 'info', str(shared_bags / 'talker')], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    assert '/topic' in done.stdout and 'std_msgs/msg/String' in done.stdout
    bad = subprocess.run([str(exe), 'info', str(tmp_path / 'none')], capture_output=True,
                         text=True, timeout=60, env=dict(os.environ))
    assert bad.returncode == 1 and bad.stderr.startswith('sysid: error: ')
    assert 'Traceback' not in bad.stderr
