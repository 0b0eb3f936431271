"""The families of virtual patients by name (``patient.model``), and their parameters.

May import the other ``patient`` modules.
"""

from __future__ import annotations

from typing import Any, Mapping

from fluid_ros.errors import ParameterError
from fluid_ros.patient.bighamian2016 import Bighamian2016
from fluid_ros.patient.family import FamilyParam, PatientFamily, SessionStart
from fluid_ros.patient.fda_cvs import FdaCardiovascular
from fluid_ros.patient.hahn import HahnVolumeKinetics

FAMILIES: dict[str, type[PatientFamily]] = {
    f.name: f for f in (Bighamian2016, HahnVolumeKinetics, FdaCardiovascular)}
DEFAULT = Bighamian2016.name


def parameters() -> tuple[FamilyParam, ...]:
    """Every family's parameters, in family order (names are unique across families).

    Returns
    -------
    tuple of FamilyParam
        The ``params`` of every family of ``FAMILIES``, concatenated.
    """
    out = [fp for fam in FAMILIES.values() for fp in fam.params]
    names = [fp.name for fp in out]
    assert len(set(names)) == len(names), 'two families declare one parameter name'
    return tuple(out)


def build(name: str, values: Mapping[str, Any], start: SessionStart) -> PatientFamily:
    """The family ``name`` with its parameters from ``values`` (defaults where absent).

    Parameters
    ----------
    name : str
        The family's name (``patient.model``), a key of ``FAMILIES``.
    values : Mapping[str, Any]
        Parameter values by full dotted name; the family reads its own and takes its
        defaults for those absent.
    start : SessionStart
        What the family is started from.

    Returns
    -------
    PatientFamily
        A new instance of the family ``name``.

    Raises
    ------
    ParameterError
        If ``name`` is not a known family (and, from the family, if a parameter is out of
        its range).
    """
    if name not in FAMILIES:
        raise ParameterError(f'patient.model: {name!r} is not one of {sorted(FAMILIES)}')
    return FAMILIES[name](values, start)
