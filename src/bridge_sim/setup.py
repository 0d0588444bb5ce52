"""Install bridge_sim as an ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'bridge_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['scenarios/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description='Vehicle-bridge interaction simulator for drive-by bridge identification.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'bridge_sim_node = bridge_sim.node:main',
            'simulate = bridge_sim.simulate_cli:main',
        ],
    },
)
