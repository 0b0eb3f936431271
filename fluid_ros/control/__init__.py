"""Controllers: protocol, RHC, PID (and its tuning), observer, measurement gate.

May import ``ocp``, ``patient`` and ``errors``; never the pump, the run layer or ROS.
"""
