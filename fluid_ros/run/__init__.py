"""Running the core: scenarios, the factory, the in-process loop, metrics, cohorts, trials.

Also the schema of the scenario parameters and the reachability oracle. May import every
core layer below it (``pump``, ``control``, ``ocp``, ``patient``); never ``graph``,
``io``, ``nodes`` or ``cli``.
"""
