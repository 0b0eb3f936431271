"""fluid_ros: a ROS 2 testbed for closed-loop fluid resuscitation (msg_docs/architecture.md).

Layers, lowest first; a module imports only from its own layer and the ones below it
(test/test_layers.py checks it), and nothing outside ``nodes`` imports rclpy:

``errors``, ``blas`` → ``patient`` → ``ocp`` → ``control`` → ``pump`` → ``run`` →
``graph`` → ``io`` → ``nodes`` → ``cli``.
"""
