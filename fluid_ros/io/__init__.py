"""Files and views of runs: bags, typed records, redrive and compare, reports, live view.

Bags are written, read and recovered here; the live view's ROS-free part lives here too.
May import ``graph`` (its topic table) and the core; never ``nodes`` or ``cli``.
"""
