import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import fluid_ros_command

from fluid_ros import cli

SUMMARY_KEYS = {'target_bv_ml', 'final_bv_ml', 'final_error_pct', 'overshoot_pct',
                'settling_time_min', 'iae_ml_min', 'mdpe_pct', 'mdape_pct', 'wobble_pct',
                'divergence_pct_per_h', 'total_volume_ml', 'peak_rate_ml_min',
                'first_dose_ml_min', 'bound_violations', 'step_time_ms'}


def fluid_ros(*args, check=True):
    r = subprocess.run(fluid_ros_command() + list(args), capture_output=True, text=True,
                       timeout=300)
    if check:
        assert r.returncode == 0, r.stderr
    return r


def test_simulate_writes_contract(tmp_path):
    fluid_ros('simulate', '--scenario', 'paper-noise', '--controllers', 'rhc,pid',
              '--out', str(tmp_path), '--seed', '5')
    s = json.loads((tmp_path / 'summary.json').read_text())
    assert s['scenario'] == 'paper-noise' and s['seed'] == 5
    for c in ('rhc', 'pid'):
        assert SUMMARY_KEYS <= set(s['controllers'][c])
        assert set(s['controllers'][c]['step_time_ms']) == {'median', 'p99', 'max'}
    # the solver call alone, for the controller that solves something; inside its step
    rhc = s['controllers']['rhc']
    assert 'solve_time_ms' not in s['controllers']['pid']
    assert 0 < rhc['solve_time_ms']['median'] < rhc['step_time_ms']['median']
    assert s['controllers']['rhc']['plan_fidelity_ml'] <= 1.0
    rows = list(csv.DictReader((tmp_path / 'trajectory.csv').open()))
    assert len(rows) == 61 and rows[0]['t_min'] == '0'
    assert {'rhc_true_bv_ml', 'rhc_measured_bv_ml', 'rhc_command_ml_min',
            'rhc_delivered_ml_min', 'rhc_infused_ml', 'pid_true_bv_ml'} <= set(rows[0])
    png = (tmp_path / 'figure.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10000


def test_trajectory_csv_keeps_a_run_that_ended_early(tmp_path):
    """A launch whose first loop's bag is incomplete still writes every row.

    Seen: a traceback and the CSV cut off, when the first run was the shorter one.
    """
    from fluid_ros.io import report

    def run(n: int, bv: float) -> dict:
        return {'t_min': [float(k) for k in range(n + 1)], 'true_bv_ml': [bv] * (n + 1),
                'measured_bv_ml': [bv] * n, 'command_ml_min': [1.0] * n,
                'delivered_ml_min': [1.0] * n, 'infused_ml': [float(k) for k in range(n + 1)]}
    report.write_trajectory_csv({'rhc': run(3, 4000.0), 'pid': run(5, 4500.0)},
                                tmp_path / 'trajectory.csv')
    rows = list(csv.DictReader((tmp_path / 'trajectory.csv').open()))
    assert [r['t_min'] for r in rows] == ['0', '1', '2', '3', '4', '5']
    assert [r['rhc_true_bv_ml'] for r in rows] == ['4000.000000'] * 4 + ['', '']
    assert [r['rhc_delivered_ml_min'] for r in rows] == ['1.000000'] * 3 + ['', '', '']
    assert [r['pid_infused_ml'] for r in rows] == [f'{k}.000000' for k in range(6)]


def test_ocp_json_contract():
    out = json.loads(fluid_ros('ocp', '--scenario', 'paper', '--json').stdout)
    assert len(out['t_min']) >= 500 and len(out['u_ml_min']) == len(out['t_min'])
    assert len(out['bv_pred_ml']) == len(out['t_min'])
    assert set(out['model']) == {'K_per_min', 'alpha', 'V_B0_ml', 'initial_state'}
    assert set(out['bounds']) == {'u_min_ml_min', 'u_max_ml_min', 'volume_cap_ml'}
    tr = out['transcription']
    assert {'rbf', 'node_family', 'n_nodes', 'epsilon', 'solver', 'condition_number'} <= set(tr)
    assert out['fidelity_ml'] <= 1.0
    assert max(out['u_ml_min']) <= out['bounds']['u_max_ml_min'] + 0.1


def test_ocp_overrides():
    out = json.loads(fluid_ros('ocp', '--json', '--nodes', '12', '--rbf', 'multiquadric',
                               '--node-family', 'cgl', '--solver', 'ipopt').stdout)
    tr = out['transcription']
    assert (tr['n_nodes'], tr['rbf'], tr['node_family'], tr['solver']) == (
        12, 'multiquadric', 'cgl', 'ipopt')


def test_ocp_convergence_json():
    rows = json.loads(fluid_ros('ocp', '--convergence', '--json').stdout)['rows']
    fid = {r['n_nodes']: r['fidelity_ml'] for r in rows}
    assert fid[16] < fid[4] / 100
    assert all(r['epsilon'] > 0 and r['condition_number'] <= 1e8 for r in rows)


@pytest.mark.parametrize('args, match', [
    (['simulate', '--scenario', 'nope'], 'unknown scenario'),
    (['simulate', '--controllers', 'mpc'], '--controllers'),
    (['simulate', '--set', 'patient.K_per_min=-1'], 'patient.K_per_min'),
    (['simulate', '--set', 'oops'], 'name=value'),
    (['ocp', '--epsilon', '1e-5'], 'singular'),
    (['launch', '--set', 'graph.sessions_file=x.jsonl', '--domain-id', '1'],
     'fluid-ros trial --through-graph'),
    (['trial', '--controller', 'mine=python x.py'], 'need --through-graph'),
    (['trial', '--through-graph', '--resume'], 'from the start'),
    (['trial', '--through-graph', '--controllers', 'pid_estimate'], 'in-process only'),
    (['trial', '--through-graph', '--controller', 'x=wait'], 'NAME=wait'),
    (['simulate', '--set', 'pump.fault_times_min=[5]', '--set', 'graph.mode=paced'],
     'pump.fault_times_min'),
])
def test_bad_input_is_a_clear_error_not_a_traceback(args, match):
    r = fluid_ros(*args, check=False)
    assert r.returncode == 2
    assert match in r.stderr and 'Traceback' not in r.stderr


def test_unwritable_out_dir(tmp_path):
    f = tmp_path / 'file'
    f.write_text('')
    r = fluid_ros('simulate', '--out', str(f / 'sub'), check=False)
    assert r.returncode == 2 and 'not writable' in r.stderr


VERBS = ('simulate', 'ocp', 'launch', 'report', 'compare', 'redrive', 'replay', 'bag-recover',
         'trial', 'target', 'check-controller')


@pytest.mark.parametrize('verb', VERBS)
def test_help_for_every_verb(verb):
    out = fluid_ros(verb, '--help').stdout
    assert out.startswith('usage: fluid-ros ' + verb)


def test_parser_has_the_contracted_verbs():
    ap = cli.build_parser()
    verbs = ap._subparsers._group_actions[0].choices
    assert set(VERBS) == set(verbs)


def _bad_files(tmp: Path) -> dict[str, Path]:
    """Each hostile scenario file of the safety review, made on the spot."""
    import os
    f = {}
    f['non_utf8'] = tmp / 'latin1.yaml'
    f['non_utf8'].write_bytes('/**:\n  ros__parameters:\n    scenario: {name: "caf\xe9"}\n'
                              .encode('latin-1'))
    f['random'] = tmp / 'random.yaml'
    f['random'].write_bytes(np.random.default_rng(0).bytes(4096))
    f['huge'] = tmp / 'huge.yaml'
    with open(f['huge'], 'wb') as fh:
        fh.truncate(50 * 1024 * 1024)                     # 50 MB (sparse)
    f['alias_bomb'] = tmp / 'bomb.yaml'
    f['alias_bomb'].write_text('a: &a ["x","x","x","x","x","x","x","x","x"]\n'
                               + ''.join(f'{c}: &{c} [*{p},*{p},*{p},*{p},*{p},*{p},*{p}]\n'
                                         for p, c in zip('abcdefgh', 'bcdefghi')))
    f['duplicate'] = tmp / 'dup.yaml'
    f['duplicate'].write_text('/**:\n  ros__parameters:\n    scenario:\n'
                              '      target_bv_ml: 5000.0\n      target_bv_ml: 12000.0\n')
    f['fifo'] = tmp / 'fifo.yaml'
    os.mkfifo(f['fifo'])
    f['dev_zero'] = Path('/dev/zero')
    return f


@pytest.mark.parametrize('kind, match', [
    ('non_utf8', 'not UTF-8'), ('random', 'not UTF-8'), ('huge', 'limit'),
    ('alias_bomb', 'aliases are not allowed'), ('duplicate', 'duplicate key'),
    ('fifo', 'not a regular file'), ('dev_zero', 'not a regular file')])
def test_hostile_scenario_files_give_one_line_and_exit_2(tmp_path, kind, match):
    path = _bad_files(tmp_path)[kind]
    r = fluid_ros('simulate', '--scenario', str(path), '--out', str(tmp_path / 'o'),
                  check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and str(path) in lines[0], r.stderr


@pytest.mark.parametrize('args, match', [
    (['simulate', '--seed', '-1'], 'sensor.seed'),
    (['simulate', '--set', 'rhc.epsilon=10000', '--controllers', 'rhc'], 'rhc.epsilon=10000'),
    (['ocp', '--epsilon', '10000'], 'rhc.epsilon=10000'),
    (['launch', '--set', 'rhc.epsilon=10000', '--controllers', 'rhc', '--domain-id', '1'],
     'rhc.epsilon=10000'),
    (['launch', '--domain-id', '-1'], 'outside [0, 101]'),
    (['launch', '--domain-id', '102'], 'outside [0, 101]'),
    (['trial', '--patients-per-task', '-1'], '--patients-per-task: must be in [0, 1000]'),
])
def test_out_of_range_arguments_are_refused_before_any_work(args, match):
    r = fluid_ros(*args, check=False)
    assert r.returncode == 2, r.stderr
    assert match in r.stderr and 'Traceback' not in r.stderr


def test_an_out_of_range_ros_domain_id_in_the_environment_is_refused(tmp_path):
    import os
    exe = Path(sys.executable).parent / 'fluid-ros'
    env = dict(os.environ, ROS_DOMAIN_ID='150', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    r = subprocess.run([str(exe), 'launch', '--controllers', 'pid', '--out',
                        str(tmp_path / 'o')], capture_output=True, text=True, timeout=120,
                       env=env)
    assert r.returncode == 2 and 'ROS_DOMAIN_ID' in r.stderr and 'outside [0, 101]' in r.stderr
    assert 'Traceback' not in r.stderr and not (tmp_path / 'o' / 'logs').exists()
