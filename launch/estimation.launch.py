"""
Launch the plant with the Kalman filter and the Luenberger observer (full ROS 2 installs).

    ros2 launch estimation_nodes estimation.launch.py preset:=tank       # or preset:=fopdt
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

# Params files of plant, kalman and observer: the tank shares one file (/** + sections).
PRESETS = {'tank': ('tank.yaml', 'tank.yaml', 'tank.yaml'),
           'fopdt': ('plant_fopdt.yaml', 'kalman_fopdt.yaml', 'observer_fopdt.yaml')}


def _nodes(context, *args, **kwargs):
    preset = LaunchConfiguration('preset').perform(context)
    if preset not in PRESETS:
        raise RuntimeError(f'preset must be one of {", ".join(PRESETS)}; got {preset!r}')
    config = os.path.join(get_package_share_directory('estimation_nodes'), 'config')
    plant, kalman, observer = (os.path.join(config, name) for name in PRESETS[preset])
    rate = LaunchConfiguration('real_time_factor')
    return [
        Node(package='estimation_nodes', executable='plant', name='plant', output='screen',
             parameters=[plant,
                         {'real_time_factor': rate}]),
        Node(package='estimation_nodes', executable='kalman', name='kalman', output='screen',
             parameters=[kalman]),
        Node(package='estimation_nodes', executable='observer', name='observer',
             output='screen', parameters=[observer]),
    ]


def generate_launch_description():
    """Plant, kalman and observer with the preset's params files."""
    return LaunchDescription([
        DeclareLaunchArgument('preset', default_value='tank',
                              description='tank (water tank) or fopdt (T=5, K=2, tau=3)'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='simulated seconds per wall-clock second'),
        OpaqueFunction(function=_nodes),
    ])
