"""The pump side: safety logic, command authority, NE-1000 codec, serial backend, stand-in.

Safety logic is the limits, the command watchdog and the volume cap. May import
``patient`` (units), ``errors`` and lower; never a controller, a run or ROS.
"""
