"""Re-drive a controller from a recording (open loop).

Feed the recorded measurement stream of a bag into a freshly built controller and record
the commands it would have given — to check a new controller version against a recorded
HIL session. Before each step the controller is told the rate that was *actually
delivered* over the previous period, exactly as in the loop (its observer predicts with
what the patient received, not with what it asked for). May import ``io`` and the core.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros import graph
from fluid_ros.io import bag, records, run_bag
from fluid_ros.io.compare import difference
from fluid_ros.patient.sensor import Sample, sample_fields
from fluid_ros.run import factory


def redrive(src: str | Path, controller: str, params: Mapping[str, Any],
            out_bag: str | Path) -> dict[str, Any]:
    """Run ``controller`` open loop on ``src``'s measurements; write ``out_bag``.

    Each recorded control instant is one step of the new controller: it gets the recorded
    measured BV (the paper's sensor) or the recorded sample with its time (any other
    sensor), the recorded infused volume, and the rate delivered over the previous period.
    The new run is recorded with the source's true BV, delivered rates and infused volumes.

    Parameters
    ----------
    src : str or Path
        The recording (a bag of one loop).
    controller : str
        The controller to build (``factory.controller``: ``rhc``, ``pid``, a variant); also
        the new bag's namespace.
    params : Mapping
        Validated parameters (flat ``section.name`` keys): the controller's, the sensor's
        (``sensor.kind``, the measurement topic); embedded in ``out_bag``.
    out_bag : str or Path
        The new bag directory (must not exist, or be empty).

    Returns
    -------
    dict
        ``controller``, ``steps`` (the number of steps re-driven) and the entries of
        `difference` between the recorded commands and the new ones [mL/min] (new −
        recorded; the divergence time in [min]).

    Raises
    ------
    BagError
        When ``src`` cannot be read or holds no records (from `records.from_bag`), holds
        more than one loop, or ``out_bag`` cannot be written.
    ParameterError
        When ``controller`` is not a known controller or ``params`` do not suit it (from
        ``factory.controller``).
    """
    from fluid_ros.run.sim import Run, Step
    recs = records.from_bag(src)
    if len(recs) != 1:
        raise bag.BagError(f'{src}: expected one loop, found {sorted(recs)}')
    rec = next(iter(recs.values()))
    s = rec.series()
    ctrl = factory.controller(controller, params)
    run = Run(controller, describe=ctrl.describe())
    n = s['measured_bv_ml'].size
    # the paper's sensor: the measured BV; any other: the delivered samples with their times
    samples = graph.measurement_topic(params) == graph.SAMPLE
    for k in range(n):
        z = float(s['measured_bv_ml'][k])
        smp = Sample(float(s['sample_time_min'][k]), float(s['sample_value'][k]),
                     params['sensor.kind'])
        applied = float(s['delivered_ml_min'][k - 1]) if k else None
        dec = ctrl.step(float(s['t_min'][k]), smp if samples else z, float(s['infused_ml'][k]),
                        applied_rate_ml_min=applied)
        run.decisions.append(dec)
        run.steps.append(Step(float(s['t_min'][k]), float(s['true_bv_ml'][k]), z,
                              dec.rate_ml_min, float(s['delivered_ml_min'][k]),
                              float(s['infused_ml'][k + 1]), 0.0, dec.status,
                              dec.compute_time_s, sample_fields(smp)))
    run.final_t_min, run.final_true_bv_ml = float(s['t_min'][-1]), float(s['true_bv_ml'][-1])
    run_bag.write_run_bag(run, params, out_bag, controller)
    new = np.array([d.rate_ml_min for d in run.decisions])
    return {'controller': controller, 'steps': n,
            **difference(s['t_min'][:n], s['command_ml_min'][:n], new)}


