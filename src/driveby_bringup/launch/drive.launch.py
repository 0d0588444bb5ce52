"""
Launch the simulated drive: bridge_sim_node, vehicle_sensor_node, modeshape_estimator_node.

Each node first loads its defaults (``share/driveby_bringup/config/<node>.yaml``), then
``params_file`` (one YAML with a section per node, nav2 pattern; default
``share/driveby_bringup/config/drive.yaml``: the seed paper's case), then ``use_sim_time``
(sensor and estimator follow ``/clock`` from bridge_sim_node, which is the clock source).

    ros2 launch driveby_bringup drive.launch.py
    ros2 launch driveby_bringup drive.launch.py params_file:=/path/to/my_drive.yaml
    ros2 launch driveby_bringup drive_truck.launch.py   # the two-axle truck (drive_truck.yaml)

Without a ROS install, ``ros2_ws/scripts/demo.py`` (``make demo``) starts the same
executables with the same YAML files (``driveby_bringup.local_graph``).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

BRINGUP = 'driveby_bringup'
# (package, executable / node name, defaults file in share/driveby_bringup/config/)
NODES = (
    ('bridge_sim', 'bridge_sim_node', 'bridge_sim.yaml'),
    ('vehicle_sensor', 'vehicle_sensor_node', 'vehicle_sensor.yaml'),
    ('modeshape_estimator', 'modeshape_estimator_node', 'estimator.yaml'),
)
DRIVE_FILE = 'drive.yaml'


def generate_launch_description():
    """Declare the arguments and the three nodes (the paper's drive by default)."""
    return drive_description(DRIVE_FILE)


def drive_description(drive_file):
    """Return the launch description of the three nodes, ``drive_file`` the default drive."""
    params_file = LaunchConfiguration('params_file')
    use_sim_time = LaunchConfiguration('use_sim_time')
    actions = [
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare(BRINGUP), 'config', drive_file]),
            description='YAML with a section per node, applied after the package defaults'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='true',
            description='Sensor and estimator follow /clock published by bridge_sim_node'),
    ]
    for package, executable, defaults in NODES:
        parameters = [PathJoinSubstitution([FindPackageShare(BRINGUP), 'config', defaults]),
                      params_file]
        if executable != 'bridge_sim_node':   # the clock source never uses sim time
            parameters.append({'use_sim_time': use_sim_time})
        actions.append(Node(package=package, executable=executable, name=executable,
                            parameters=parameters, output='screen', emulate_tty=True))
    return LaunchDescription(actions)
