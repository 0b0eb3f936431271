"""The package's node executables: name → entry point (the table is fluid_ros.graph)."""

from importlib import import_module
from typing import Callable

from fluid_ros.graph import EXECUTABLES as ENTRY


def load(exe: str) -> Callable[[], int]:
    """Import the entry point of one executable."""
    module, _, func = ENTRY[exe].partition(':')
    return getattr(import_module(module), func)
