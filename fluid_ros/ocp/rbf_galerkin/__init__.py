"""The RBF-Galerkin direct method (the paper's), the default transcription of the RHC.

``basis`` (the RBFs of eq. 6), ``node_sets`` (the arbitrary node sets), ``guard`` (the
shape parameter ε), ``space`` (the trial, test and control bases on τ), ``transcription``
(the condensed parametric QP) and ``plan`` (its solution as functions of time). The names
most callers need are here.
"""

from fluid_ros.ocp.rbf_galerkin.plan import Plan, fine_grid_bound_violation
from fluid_ros.ocp.rbf_galerkin.transcription import RbfGalerkinOcp, TranscriptionSettings

__all__ = ['Plan', 'RbfGalerkinOcp', 'TranscriptionSettings', 'fine_grid_bound_violation']
