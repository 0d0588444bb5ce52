"""Install driveby_bringup as an ament_python package (metadata in setup.cfg)."""
from setuptools import setup

setup()
