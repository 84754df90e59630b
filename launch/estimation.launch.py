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

PRESETS = {'tank': '', 'fopdt': '_fopdt'}


def _nodes(context, *args, **kwargs):
    preset = LaunchConfiguration('preset').perform(context)
    if preset not in PRESETS:
        raise RuntimeError(f'preset must be one of {", ".join(PRESETS)}; got {preset!r}')
    config = os.path.join(get_package_share_directory('estimation_nodes'), 'config')
    suffix = PRESETS[preset]
    rate = LaunchConfiguration('real_time_factor')
    return [
        Node(package='estimation_nodes', executable='plant', name='plant', output='screen',
             parameters=[os.path.join(config, f'plant{suffix}.yaml'),
                         {'real_time_factor': rate}]),
        Node(package='estimation_nodes', executable='kalman', name='kalman', output='screen',
             parameters=[os.path.join(config, f'kalman{suffix}.yaml')]),
        Node(package='estimation_nodes', executable='observer', name='observer',
             output='screen', parameters=[os.path.join(config, f'observer{suffix}.yaml')]),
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
