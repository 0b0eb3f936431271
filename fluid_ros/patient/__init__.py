"""The virtual patient: the blood-volume model (eq. 7), hemorrhage profiles, the BV sensor.

Owns the physics every other layer is checked against. Must not import any other fluid_ros
layer but ``errors``.
"""
