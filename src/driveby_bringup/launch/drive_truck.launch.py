"""
Launch the simulated truck drive: drive.launch.py with ``config/drive_truck.yaml``.

The 12 t two-axle truck (bridge_sim scenario ``truck``) crosses the paper's bridge; its
four accelerometers (``body_front``, ``body_rear``, ``axle_front``, ``axle_rear``) go through
vehicle_sensor_node to the estimator, which fits the bridge's modes with the truck's model
(``vehicle: scenario:truck``; passages cut on ``/vehicle/body_front/imu``).

    ros2 launch driveby_bringup drive_truck.launch.py
    ros2 launch driveby_bringup drive_truck.launch.py params_file:=/path/to/my_truck.yaml
"""
from pathlib import Path
import runpy

DRIVE_FILE = 'drive_truck.yaml'
# the three nodes as drive.launch.py starts them (installed beside this file)
_DRIVE = runpy.run_path(str(Path(__file__).with_name('drive.launch.py')))


def generate_launch_description():
    """Declare the arguments and the three nodes of the truck drive."""
    return _DRIVE['drive_description'](DRIVE_FILE)
