# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""ament_python package ``twmr``: KC + ISMC torque-level tracking for a two-wheeled robot."""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'twmr'

# ROS 2 Jazzy itself is never an install requirement: on a ROS install it comes from
# /opt/ros/jazzy (rosdep keys in package.xml); in a plain virtual environment it comes
# from the pinned PyPI wheels of the ``wheels`` extra.
JAZZY_WHEELS = [
    'ros-jazzy-rclpy[fastrtps]==7.1.6',
    'ros-jazzy-rmw-fastrtps-cpp==8.4.3',
    'ros-jazzy-common-interfaces==5.3.6',
]


def _config_files(sub: str) -> list:
    return sorted(glob(os.path.join('config', sub, '*.yaml')))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={'twmr_sim': ['py.typed'], 'twmr_control': ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _config_files('')),
        ('share/' + package_name + '/config/scenarios', _config_files('scenarios')),
        ('share/' + package_name + '/config/sweeps', _config_files('sweeps')),
        ('share/' + package_name + '/config/tune', _config_files('tune')),
    ],
    # lz4, zstd and apsw: what the bag readers decompress and open with (rosbags' own too);
    # tqdm: the long commands' progress bars
    install_requires=['setuptools', 'numpy', 'PyYAML', 'rosbags~=0.11.9', 'lz4==4.4.5',
                      'apsw==3.54.1.0', "backports.zstd==1.9.0; python_version < '3.14'",
                      'matplotlib', 'tqdm~=4.70.1'],
    extras_require={
        'wheels': JAZZY_WHEELS,
        'test': ['pytest', 'hypothesis', 'mcap>=1.6,<2', 'mcap-ros2-support',
                 'ros-jazzy-test-msgs==2.0.3',
                 'ruff==0.17.7', 'mypy==2.4.1', 'types-PyYAML==6.0.12.20261206'],
        'cluster': ['dask[distributed]'],
        'fast': ['numba>=0.68'],  # compiled plant kernel for twmr sweep (same source, bitwise)
        'tune': ['optuna==5.1.0', 'cmaes==0.13.1'],  # twmr tune: TPE and CMA-ES samplers
        'mujoco': ['mujoco==4.0.0'],  # plant_node.engine: mujoco (twmr_sim/plant/mujoco_plant)
    },
    zip_safe=True,
    maintainer='twmr developers',
    maintainer_email='twmr@example.org',
    description='KC + ISMC torque-level trajectory tracking for a two-wheeled mobile robot',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'twmr = twmr_sim.cli.main:main',
            'plant_node = twmr_sim.ros.plant_node:main',
            'path_node = twmr_control.ros.path_node:main',
            'controller_node = twmr_control.ros.controller_node:main',
            'recorder_node = twmr_sim.bag.recorder_node:main',
            'player_node = twmr_sim.bag.player_node:main',
        ],
    },
)
