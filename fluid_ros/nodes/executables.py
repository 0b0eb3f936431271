"""The package's node executables: name → entry point (setup.py reads this table)."""

from importlib import import_module
from typing import Callable

ENTRY: dict[str, str] = {
    'patient': 'fluid_ros.nodes.patient:main',
    'controller': 'fluid_ros.nodes.controller:main_rhc',
    'pid_controller': 'fluid_ros.nodes.controller:main_pid',
    'pump': 'fluid_ros.nodes.pump:main',
    'recorder': 'fluid_ros.nodes.recorder:main',
    'replay': 'fluid_ros.nodes.replay:main',
    'pump_standin': 'fluid_ros.pump_standin:main',
}


def load(exe: str) -> Callable[[], int]:
    """Import the entry point of one executable."""
    module, _, func = ENTRY[exe].partition(':')
    return getattr(import_module(module), func)
