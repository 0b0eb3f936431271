"""rclpy nodes: thin adapters between ROS 2 topics/parameters and the core objects."""

import os

# Node processes do tiny dense linear algebra; OpenBLAS worker threads only spin against
# each other and the DDS threads on a small machine (measured: the RHC loop's lockstep
# session took 3.0 s with them, 0.37 s without). Must be set before numpy is imported;
# a user's explicit setting wins.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
