"""fluid_ros: ament_python package that also installs with plain pip (no ROS 2 needed)."""

import runpy
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'fluid_ros'
# One table of node executables: fluid_ros/graph/__init__.py (standard library only).
NODES = runpy.run_path('fluid_ros/graph/__init__.py')['EXECUTABLES']

# rclpy and the message packages come from a ROS 2 install, or — only where there is
# none — from the PyPI wheels in the ``ros-wheels`` extra (pinned; never installed over
# a distro rclpy: scripts/setup-venv.sh decides).
ROS_WHEELS = [
    'ros-kilted-rclpy==9.1.2',
    'ros-kilted-std-msgs==5.5.1',
    'ros-kilted-diagnostic-msgs==5.5.1',
    'ros-kilted-rosgraph-msgs==2.3.0',
    'ros-kilted-rcl-interfaces==2.3.0',
    'ros-kilted-lifecycle-msgs==2.3.0',
    'ros-kilted-rmw-fastrtps-cpp==9.3.3',
]
# What scripts/build-interfaces.sh builds fluid_ros_interfaces with from those wheels: ament_cmake
# and the rosidl generators, and the parts of them their own wheels do not pull in.
ROS_BUILD_WHEELS = [
    'ros-kilted-ament-cmake==2.7.3',
    *(f'ros-kilted-ament-cmake-{part}==2.7.3' for part in (
        'core', 'export-definitions', 'export-dependencies', 'export-include-directories',
        'export-interfaces', 'export-libraries', 'export-link-flags', 'export-targets',
        'gen-version-h', 'include-directories', 'libraries', 'python', 'target-dependencies',
        'test', 'version')),
    'ros-kilted-ament-cmake-ros-core==0.14.5',
    'ros-kilted-ament-package==0.17.2',
    'ros-kilted-rosidl-default-generators==1.7.1',
    'ros-kilted-rosidl-core-generators==0.3.1',
    'catkin-pkg==1.1.1',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE + '.graph': ['loopback.fastdds.xml'],
                  PACKAGE + '.patient': ['data/*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/config/cohorts', glob('config/cohorts/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/msg_docs', glob('msg_docs/*.md')),
        ('share/' + PACKAGE + '/foxglove', glob('foxglove/*.json')),
    ],
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'numpy>=2.0,<3',
        'scipy>=1.11',
        'casadi>=3.6.5,<4',
        'daqp==0.11.0',             # the RHC's QP on the hot path, through its own API
        'pyyaml>=6',
        'matplotlib>=3.7',
        'mcap>=1.2,<2',
        'mcap-ros2-support>=0.5,<1',
        'pyserial==3.5',
        'zstandard>=0.21',
        'rosbags==0.11.9',          # typestore: CDR for bags recorded without rclpy
        'tqdm==4.70.1',             # fluid-ros trial: progress and ETA
        'threadpoolctl==3.8.0',     # single-threaded BLAS in every process (fluid_ros/blas.py)
    ],
    # Used by one verb each, imported only there (never by a node process at import time:
    # test_packaging.py); without them that verb says which extra to install.
    extras_require={
        'trial': ['dask==2026.8.0',           # fluid-ros trial --scheduler: a Dask cluster
                  'distributed==2026.8.0'],
        'live': ['foxglove-sdk==0.30.3'],     # fluid-ros launch --live: the Foxglove server
        'ros-wheels': ROS_WHEELS + ROS_BUILD_WHEELS,
        # colcon + ament_package: the test that builds the package the way a ROS 2 user does
        'test': ['pytest>=8', 'ruff==0.17.7', 'control==0.10.2', 'colcon-core==0.21.3',
                 'colcon-ros==0.5.0', 'ros-ament-package==0.17.2',
                 'websockets==17.4'],        # the live-view test's Foxglove client
        'bench': ['do-mpc==5.1.2'],
    },
    # not zip-safe: modules open files beside them by Path(__file__) (graph's Fast DDS
    # profile, the checkout's config/), which a zipped egg does not have
    zip_safe=False,
    maintainer='fluid_ros developers',
    maintainer_email='dev@fluid-ros.invalid',
    description='ROS 2 testbed for closed-loop fluid resuscitation (RBF-Galerkin RHC vs PID)',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'fluid-ros = fluid_ros.cli:main',
            *(f'{exe} = {target}' for exe, target in NODES.items()),
        ],
    },
)
