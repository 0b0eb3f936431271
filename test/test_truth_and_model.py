"""The virtual patient (patient.*) and the controllers' belief (model.*) are apart."""

import json

import numpy as np
import pytest
from conftest import fluid_ros_cli

from fluid_ros.nodes import controller as controller_node
from fluid_ros.run import factory, scenarios, sim


def _decisions(params, name, z):
    ctrl = factory.controller(name, params)
    return [ctrl.step(float(k), zk, 20.0 * k).rate_ml_min for k, zk in enumerate(z)]


@pytest.mark.parametrize('name', ['rhc', 'pid'])
def test_controllers_never_read_the_patient(paper, name):
    """Same measurements → the same doses, whatever patient.* and hemorrhage.* say."""
    z = [4950.0, 4962.0, 4981.0, 4990.0, 5003.0]     # near the target: not saturated
    other = scenarios.with_overrides(paper, [('patient.K_per_min', 0.12),
                                             ('patient.alpha', 0.5),
                                             ('patient.V_B0_ml', 5000.0),
                                             ('hemorrhage.breakpoints_min', [0.0]),
                                             ('hemorrhage.rates_ml_min', [20.0])])
    assert _decisions(paper, name, z) == _decisions(other, name, z)
    # ... and do change with what they believe
    believed = scenarios.with_overrides(paper, [('model.K_per_min', 0.12),
                                                ('model.alpha', 0.5)])
    assert _decisions(paper, name, z) != _decisions(believed, name, z)


def test_controller_nodes_do_not_even_declare_the_patient():
    assert 'patient' not in controller_node.GROUPS and 'hemorrhage' not in controller_node.GROUPS
    assert 'model' in controller_node.GROUPS


def test_v_b0_only_normalises_eq7(paper):
    """patient.V_B0_ml changes no trajectory (eq. 7 in mL does not contain it)."""
    ref = sim.run(paper, 'rhc').series()
    moved = scenarios.with_overrides(paper, [('patient.V_B0_ml', 5500.0)])
    got = sim.run(moved, 'rhc').series()
    for k in ('true_bv_ml', 'delivered_ml_min', 'command_ml_min'):
        assert np.max(np.abs(got[k] - ref[k])) < 1e-6, k


def test_the_simulator_integrates_the_patient_not_the_model(paper):
    fast = scenarios.with_overrides(paper, [('patient.K_per_min', 0.12),
                                            ('patient.alpha', 0.5)])
    a, b = sim.run(paper, 'pid').series(), sim.run(fast, 'pid').series()
    assert np.max(np.abs(a['true_bv_ml'] - b['true_bv_ml'])) > 10.0


def test_summary_reports_patient_and_model(tmp_path):
    r = fluid_ros_cli(['simulate', '--controllers', 'pid', '--out', str(tmp_path),
                       '--set', 'patient.K_per_min=0.12'])
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / 'summary.json').read_text())
    assert s['patient']['patient.K_per_min'] == 0.12
    assert s['model'] == {'model.K_per_min': 0.05, 'model.alpha': 1.5}
    assert 'hemorrhage.rates_ml_min' in s['patient']
