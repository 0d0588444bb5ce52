"""Install driveby_studies as an ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'driveby_studies'
DESCRIPTION = 'Reproduction studies of the seed paper and beyond.'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description=DESCRIPTION,
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'reproduce = driveby_studies.reproduce:main',
            'sweep = driveby_studies.sweep_cli:main',
        ],
    },
)
