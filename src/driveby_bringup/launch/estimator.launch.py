"""
Launch modeshape_estimator_node alone, e.g. on a real instrumented vehicle.

The estimator subscribes to ``imu_topic`` (``sensor_msgs/Imu``, specific force, z up) and
``odom_topic`` (``nav_msgs/Odometry`` in frame ``bridge``: chainage and speed); remap them
to your IMU driver and position source:

    ros2 launch driveby_bringup estimator.launch.py imu_topic:=/imu/data
        odom_topic:=/bridge/odom params_file:=/path/to/bridge.yaml   (one line)

``params_file`` defaults to ``share/driveby_bringup/config/estimator.yaml``.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'modeshape_estimator'
PARAMS_FILE = 'estimator.yaml'


def generate_launch_description():
    """Declare the arguments and the estimator node."""
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([FindPackageShare('driveby_bringup'), 'config',
                                                PARAMS_FILE]),
            description='Estimator parameters (section /modeshape_estimator_node)'),
        DeclareLaunchArgument('imu_topic', default_value='/vehicle/imu',
                              description='sensor_msgs/Imu topic of the vehicle accelerometer'),
        DeclareLaunchArgument('odom_topic', default_value='/vehicle/odom',
                              description='nav_msgs/Odometry topic with chainage and speed'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Follow /clock (true when replaying a bag)'),
        Node(package=PACKAGE, executable='modeshape_estimator_node',
             name='modeshape_estimator_node', output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('params_file'),
                         {'use_sim_time': LaunchConfiguration('use_sim_time')}],
             remappings=[('/vehicle/imu', LaunchConfiguration('imu_topic')),
                         ('/vehicle/odom', LaunchConfiguration('odom_topic'))]),
    ])
