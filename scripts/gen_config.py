"""Regenerate config/*.yaml from fluid_ros.scenarios.SCHEMA (python scripts/gen_config.py)."""

from pathlib import Path

from fluid_ros import scenarios as sc

ROOT = Path(__file__).resolve().parents[1] / 'config'
VARIANTS = {
    'paper': ({}, None,
              'Paper scenario (Grant & Mirinejad), noiseless: 900 mL withdrawn, no active bleed,\n'
              '3,940 -> 5,000 mL in 60 one-minute control steps. Every parameter, with unit and\n'
              'provenance; the schema defaults equal this file (a test checks it). One file\n'
              'drives the in-process simulator and every node:\n'
              '  fluid-ros simulate --scenario paper\n'
              '  ros2 run fluid_ros <node> --ros-args --params-file config/paper.yaml'),
    'paper-noise': ({'scenario.name': 'paper-noise', 'sensor.noise': 'uniform', 'sensor.seed': 1},
                    ['scenario.name', 'sensor.noise', 'sensor.noise_amplitude_ml', 'sensor.seed'],
                    'Paper scenario with measurement noise (Sec. III-B): bounded white noise\n'
                    '|e| <= 250 mL added to the measured blood volume, seeded. Everything else:\n'
                    'schema defaults (= paper.yaml).'),
    'paper-capped': ({'scenario.name': 'paper-capped', 'pump.volume_cap_enabled': True},
                     ['scenario.name', 'pump.volume_cap_enabled', 'pump.volume_cap_ml'],
                     "Paper scenario with a total-volume cap of 25 mL/kg (1,750 mL at the\n"
                     "assumed 70 kg): the paper's 'maximum permissible volume' as a cap.\n"
                     "With alpha = 1.5 only 1/(1+alpha) of infused fluid stays intravascular in\n"
                     "the long run, so under this cap the 5,000 mL target cannot be held: the\n"
                     "variant exercises the cap, not tracking."),
    'hil-smoke': ({'scenario.name': 'hil-smoke', 'scenario.duration_min': 5.0,
                   'graph.mode': 'paced', 'graph.real_time_factor': 30.0},
                  ['scenario.name', 'scenario.duration_min', 'graph.mode',
                   'graph.real_time_factor'],
                  'HIL smoke test: 5 sim-min of the paper scenario, paced at 30x (2 s wall per\n'
                  'control period), for a run with a pump in the loop:\n'
                  '  pump_standin --link /tmp/pump0 --time-scale 30 &\n'
                  '  fluid-ros launch --scenario hil-smoke --controllers rhc --pump serial '
                  '--port /tmp/pump0'),
}


def main() -> None:
    """Write every variant."""
    for name, (values, names, header) in VARIANTS.items():
        text = sc.render_yaml(sc.validate(values), names, header)
        (ROOT / f'{name}.yaml').write_text(text, encoding='utf-8')


if __name__ == '__main__':
    main()
