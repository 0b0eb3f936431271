import sys
from pathlib import Path

import pytest

from fluid_ros.errors import ParameterError
from fluid_ros.run import scenarios, schema

ROOT = Path(__file__).resolve().parents[1]


def test_paper_file_equals_schema_defaults():
    assert scenarios.load('paper') == schema.validate({})


def test_shipped_scenarios_load():
    names = scenarios.scenario_names()
    assert {'paper', 'paper-noise', 'paper-capped'} <= set(names)
    assert scenarios.load('paper-noise')['sensor.noise'] == 'uniform'
    assert scenarios.load('paper-noise')['sensor.noise_amplitude_ml'] == 250.0
    assert scenarios.load('paper-capped')['pump.volume_cap_enabled'] is True


def test_config_files_are_generated_from_schema():
    sys.path.insert(0, str(ROOT / 'scripts'))
    import gen_config
    for name, (values, names, header) in gen_config.VARIANTS.items():
        text = scenarios.render_yaml(schema.validate(values), names, header)
        assert (ROOT / 'config' / f'{name}.yaml').read_text(encoding='utf-8') == text, name


def test_parameter_doc_is_current():
    sys.path.insert(0, str(ROOT / 'scripts'))
    import gen_docs
    text = gen_docs.DOC.read_text(encoding='utf-8')
    assert gen_docs.updated(text) == text, 'run python scripts/gen_docs.py'
    for spec in schema.SCHEMA:
        assert f'`{spec.name}`' in text


@pytest.mark.parametrize('body, match', [
    ('/**:\n  ros__parameters:\n    patient:\n      K_per_min: -1.0\n', 'patient.K_per_min'),
    ('/**:\n  ros__parameters:\n    patient:\n      alpha: .nan\n', 'patient.alpha'),
    ('/**:\n  ros__parameters:\n    patient:\n      alpha: "big"\n', 'patient.alpha'),
    ('/**:\n  ros__parameters:\n    pump:\n      u_max_ml_min: 1.0e9\n', 'pump.u_max_ml_min'),
    ('/**:\n  ros__parameters:\n    pump:\n      typo_ml: 1.0\n', 'pump.typo_ml'),
    ('/**:\n  ros__parameters:\n    rhc:\n      n_nodes: 10.5\n', 'rhc.n_nodes'),
    ('/**:\n  ros__parameters:\n    rhc:\n      solver: snopt\n', 'rhc.solver'),
    ('/**:\n  ros__parameters:\n    pump:\n      volume_cap_enabled: 1\n', 'volume_cap_enabled'),
    ('/**:\n  ros__parameters:\n    scenario:\n      duration_min: 60.5\n', 'whole number'),
    ('/**:\n  ros__parameters: [1, 2]\n', 'ros__parameters'),
    ('patient: {ros__parameters: {patient: {alpha: 1.0}}}\n'
     'pid_controller: {ros__parameters: {patient: {alpha: 2.0}}}\n', 'differs'),
    ('{{{ not yaml', 'not valid YAML'),
    ('', 'expected'),
])
def test_invalid_files_give_clear_errors(tmp_path, body, match):
    f = tmp_path / 'bad.yaml'
    f.write_text(body)
    with pytest.raises(ParameterError, match=match):
        scenarios.load(str(f))


def test_missing_file_and_unknown_scenario(tmp_path):
    with pytest.raises(ParameterError, match='cannot read'):
        scenarios.load(str(tmp_path / 'nope.yaml'))
    with pytest.raises(ParameterError, match='unknown scenario'):
        scenarios.load('no-such-scenario')
