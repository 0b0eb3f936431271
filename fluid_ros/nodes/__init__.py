"""rclpy nodes: thin adapters between ROS 2 topics/parameters and the core objects."""

from fluid_ros import blas

blas.set_env()        # before numpy loads its BLAS; nodes/process.run() limits it again
