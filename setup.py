"""ament_python packaging: executables go to lib/estimation_nodes, data to share/."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'estimation_nodes'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['estimation_nodes', 'estimation_nodes.*',
                                    'sysid', 'sysid.*']),
    package_data={'sysid': ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/foxglove', glob('layouts/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='estimation_nodes maintainers',
    maintainer_email='maintainers@estimation-nodes.invalid',
    description='State estimation and system identification nodes for ROS 2 Jazzy.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant = estimation_nodes.plant:main',
            'kalman = estimation_nodes.kalman:main',
            'observer = estimation_nodes.observer:main',
            'rls = estimation_nodes.rls:main',
            'record = estimation_nodes.record:main',
            'replay = estimation_nodes.replay:main',
            'sysid = sysid.cli:main',
            'demo = estimation_nodes.demo:main',
            'live = estimation_nodes.live:main',
        ],
    },
)
