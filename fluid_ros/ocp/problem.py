"""What any direct method of the fluid-dosing OCP is given: rate bounds, volume cap, cost.

Eq. (1)'s cost weights and the bounds are the problem, not the method: every transcription
(``ocp.transcription``) takes them; ``SolverFailure`` is how any of them says "no verified
optimum". May import ``errors`` only.
"""

from __future__ import annotations

from dataclasses import dataclass

from fluid_ros.errors import ParameterError, require_range


@dataclass(frozen=True)
class CostWeights:
    """Quadratic cost of eq. (1), all terms dimensionless and integrated over t [min].

    L = q_track·((V_B − V*)/V*)² + r_rate·((u − u_ss)/u_max)² + r_rate_change·(u̇/(u_max/min))²,
    Γ = q_terminal·((V_B(t_f) − V*)/V*)².  Values are assumed (tuned here for the
    paper scenario; see msg_docs/ocp.md), not taken from the paper, which does not
    report its weights.
    """

    q_track: float = 1.0
    q_terminal: float = 0.0
    r_rate: float = 0.001
    r_rate_change: float = 0.5

    def __post_init__(self) -> None:
        for k in ('q_track', 'q_terminal', 'r_rate', 'r_rate_change'):
            require_range(f'cost.{k}', getattr(self, k), 0.0, 1e9)
        if self.q_track == 0.0 and self.q_terminal == 0.0:
            raise ParameterError('cost: q_track and q_terminal cannot both be 0')


@dataclass(frozen=True)
class OcpBounds:
    """Rate bounds [mL/min] and optional total-volume cap [mL]."""

    u_min_ml_min: float
    u_max_ml_min: float
    volume_cap_ml: float | None = None

    def __post_init__(self) -> None:
        require_range('u_min_ml_min', self.u_min_ml_min, 0.0, 1000.0)
        require_range('u_max_ml_min', self.u_max_ml_min, 0.0, 1000.0, lo_open=True)
        if self.u_min_ml_min >= self.u_max_ml_min:
            raise ParameterError('u_min_ml_min must be below u_max_ml_min')
        if self.volume_cap_ml is not None:
            require_range('volume_cap_ml', self.volume_cap_ml, 0.0, 20000.0, lo_open=True)


class SolverFailure(RuntimeError):
    """The QP/NLP solver did not return a verified optimum."""
