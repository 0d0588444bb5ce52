"""Install vehicle_sensor as an ament_python package (metadata in setup.cfg)."""
from setuptools import setup

setup()
