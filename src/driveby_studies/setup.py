"""Install driveby_studies as an ament_python package (metadata in setup.cfg)."""
from setuptools import setup

setup()
