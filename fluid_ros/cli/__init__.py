"""``fluid-ros``: the package's own command line (works without a ROS 2 install).

Verbs: ``simulate`` (in-process closed loop, paper scenarios) and ``ocp``
(one open-loop RBF-Galerkin solve, or a convergence study). Bad input gives a
one-line error on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.graph import launcher
from fluid_ros.io.bag import BagError
from fluid_ros.run import factory, scenarios

EXIT_USAGE = 2


def _parse_value(text: str) -> Any:
    import yaml
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def load_params(scenario: str, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """Scenario parameters with ``name=value`` overrides (YAML-typed values)."""
    params = scenarios.load(scenario)
    pairs = []
    for item in overrides:
        name, sep, value = item.partition('=')
        if not sep:
            raise ParameterError(f'--set expects name=value, got {item!r}')
        pairs.append((name.strip(), _parse_value(value)))
    return scenarios.with_overrides(params, pairs) if pairs else params


def _controllers(text: str) -> list[str]:
    names = [c.strip() for c in text.split(',') if c.strip()]
    bad = [c for c in names if c not in factory.CONTROLLERS]
    if not names or bad:
        raise ParameterError(f'--controllers: expected a comma list of {factory.CONTROLLERS}, '
                             f'got {text!r}')
    return names


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write JSON atomically (temp file + rename), non-finite numbers as null."""
    tmp = path.with_suffix(path.suffix + '.tmp')
    tmp.write_text(json.dumps(_jsonable(data), indent=2) + '\n', encoding='utf-8')
    tmp.replace(path)


def _out_dir(path: str) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / '.write-test'
        probe.write_text('')
        probe.unlink()
    except OSError as exc:
        raise ParameterError(f'--out {path}: not writable ({exc.strerror})') from None
    return out


def truth_and_model(params: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """For summary.json: the virtual patient and what the controllers believed.

    ``patient.*`` and ``hemorrhage.*`` (the truth) under ``patient``, ``model.*`` under
    ``model``, and whether physics lets any dosing reach the target at the session end
    (``reachability.target_reachable``) under ``reachability``.
    """
    from fluid_ros.run import reachability

    def group(*prefixes: str) -> dict[str, Any]:
        return {k: v for k, v in params.items() if k.split('.')[0] in prefixes}
    return {'patient': group('patient', 'hemorrhage'), 'model': group('model'),
            'reachability': reachability.describe(params)}


def print_summary(summary: dict[str, Any], stream: Any = sys.stdout) -> None:
    """A short human-readable table of the main metrics."""
    keys = ('final_bv_ml', 'final_error_pct', 'overshoot_pct', 'settling_time_min',
            'total_volume_ml', 'first_dose_ml_min', 'peak_rate_ml_min', 'mdape_pct',
            'bound_violations', 'plan_fidelity_ml')
    ctrls = summary['controllers']
    print(f"scenario {summary['scenario']}  seed {summary['seed']}", file=stream)
    print(f"{'metric':<22}" + ''.join(f'{c:>14}' for c in ctrls), file=stream)
    for k in keys:
        cells = []
        for c in ctrls:
            v = ctrls[c].get(k)
            cells.append(f'{v:>14.2f}' if isinstance(v, float) else f'{str(v):>14}')
        print(f'{k:<22}' + ''.join(cells), file=stream)
    for key in ('step_time_ms', 'solve_time_ms'):      # the PID solves nothing: no solve time
        print(f'{key + " median":<22}' + ''.join(
            f"{ctrls[c][key]['median']:>14.3f}" if key in ctrls[c] else f"{'–':>14}"
            for c in ctrls), file=stream)
    reach = summary.get('reachability', {})
    if reach and not reach.get('target_reachable', True):
        print(f"target_reachable: false — {reach['why']}", file=stream)


def write_report(series: dict[str, Any], params: dict[str, Any], out: Path) -> None:
    """trajectory.csv and the Fig. 1/2-style figure.png for a set of runs."""
    from fluid_ros.io import report
    report.write_trajectory_csv(series, out / 'trajectory.csv')
    report.figure(series, params['scenario.target_bv_ml'],
                  f"{params['scenario.name']}: blood volume and infusion rate", out / 'figure.png',
                  show_measured=params['sensor.noise'] != 'none',
                  volume_cap_ml=factory.volume_cap(params))


def cmd_simulate(args: argparse.Namespace) -> int:
    """In-process closed loop; writes summary.json, trajectory.csv, figure.png."""
    from fluid_ros.run import sim
    params = load_params(args.scenario, args.set)
    names = _controllers(args.controllers)
    seed = params['sensor.seed'] if args.seed is None else args.seed
    out = _out_dir(args.out)
    from tqdm import tqdm
    runs = {}
    # a bar on a terminal only (disable=None): one tick per controller's whole session
    for c in tqdm(names, desc='simulate', unit='controller', disable=None, file=sys.stderr):
        runs[c] = sim.run(params, c, seed=seed)
    if args.bag:
        from fluid_ros.io import records
        for c, r in runs.items():
            records.write_run_bag(r, dict(params, **{'sensor.seed': seed}),
                                  Path(args.bag) / c / 'bag', c)
    summary = {'scenario': params['scenario.name'], 'seed': seed, **truth_and_model(params),
               'controllers': {c: sim.summary(r, params) for c, r in runs.items()}}
    write_json(out / 'summary.json', summary)
    write_report({c: r.series() for c, r in runs.items()}, params, out)
    print_summary(summary)
    print(f'wrote {out}/summary.json, trajectory.csv, figure.png')
    return 0


def _ocp_for(params: dict[str, Any], args: argparse.Namespace, n_nodes: int | None = None):
    from dataclasses import replace

    from fluid_ros.ocp.rbf_galerkin import RbfGalerkinOcp
    s = factory.transcription(params)
    over: dict[str, Any] = {}
    if n_nodes is not None or args.nodes is not None:
        over['n_nodes'] = n_nodes if n_nodes is not None else args.nodes
    for name in ('rbf', 'node_family', 'solver', 'epsilon'):
        if getattr(args, name) is not None:
            over[name] = getattr(args, name)
    s = replace(s, **over)
    return RbfGalerkinOcp(factory.controller_model(params), factory.bounds(params), s,
                          factory.weights(params))


def _solve_open_loop(ocp: Any, params: dict[str, Any]):
    m = factory.controller_model(params)
    x0 = m.state_at_rest(params['scenario.initial_bv_ml'])
    return ocp.solve(0.0, x0, 0.0, params['scenario.target_bv_ml'],
                     params['scenario.duration_min'], params['rhc.hemorrhage_estimate_ml_min'],
                     factory.volume_cap(params) or math.inf)


def cmd_ocp(args: argparse.Namespace) -> int:
    """One open-loop solve from the initial state, or a convergence study over N."""
    from fluid_ros.ocp.rbf_galerkin import fine_grid_bound_violation
    params = load_params(args.scenario, args.set)
    v_hat = params['rhc.hemorrhage_estimate_ml_min']
    if args.convergence:
        rows = []
        for n in range(4, 41, 2):
            ocp = _ocp_for(params, args, n_nodes=n)
            plan = _solve_open_loop(ocp, params)
            rows.append({'n_nodes': n, 'epsilon': ocp.epsilon,
                         'condition_number': ocp.condition_number, 'cost': plan.cost,
                         'fidelity_ml': plan.fidelity_ml(v_hat),
                         'solve_time_ms': plan.solve_time_s * 1e3})
        if args.json:
            print(json.dumps(_jsonable({'scenario': params['scenario.name'], 'rows': rows})))
        else:
            print(f"{'N':>4} {'epsilon':>9} {'cond(Phi)':>10} {'cost':>12} {'fidelity_mL':>12} "
                  f"{'solve_ms':>9}")
            for r in rows:
                print(f"{r['n_nodes']:>4} {r['epsilon']:>9.4f} {r['condition_number']:>10.2e} "
                      f"{r['cost']:>12.7f} {r['fidelity_ml']:>12.3e} {r['solve_time_ms']:>9.3f}")
        return 0
    ocp = _ocp_for(params, args)
    plan = _solve_open_loop(ocp, params)
    m = ocp.model
    t = np.linspace(0.0, params['scenario.duration_min'], 601)
    out = {'scenario': params['scenario.name'], 't_min': t, 'u_ml_min': plan.u_ml_min(t),
           'bv_pred_ml': plan.bv_ml(t), 'cost': plan.cost,
           'model': {'K_per_min': m.K_per_min, 'alpha': m.alpha, 'V_B0_ml': m.V_B0_ml,
                     'initial_state': plan.x0},
           'bounds': {'u_min_ml_min': ocp.bounds.u_min_ml_min,
                      'u_max_ml_min': ocp.bounds.u_max_ml_min,
                      'volume_cap_ml': ocp.bounds.volume_cap_ml},
           'transcription': ocp.describe(), 'fidelity_ml': plan.fidelity_ml(v_hat),
           'fine_grid_bound_excursion_ml_min': fine_grid_bound_violation(plan, ocp.bounds),
           'solve_time_ms': plan.solve_time_s * 1e3}
    if args.json:
        print(json.dumps(_jsonable(out)))
    else:
        d = out['transcription']
        volume = plan.mean_rate_ml_min(0.0, t[-1]) * t[-1]
        print(f"cost {plan.cost:.6f}  fidelity {out['fidelity_ml']:.3e} mL  "
              f"BV(T) {out['bv_pred_ml'][-1]:.1f} mL  volume {volume:.0f} mL")
        print(f"rbf {d['rbf']}  nodes {d['node_family']} N={d['n_nodes']}  "
              f"eps {d['epsilon']:.4f}  cond {d['condition_number']:.2e}  solver {d['solver']}")
    return 0


def cmd_launch(args: argparse.Namespace) -> int:
    """Run the node graph (one loop per controller), wait for the session, summarise."""
    from fluid_ros.io import records
    over = list(args.set)
    if args.mode:
        over.append(f'graph.mode={args.mode}')
    if args.rate is not None:
        over.append(f'graph.real_time_factor={args.rate}')
    if args.pump == 'serial':
        over += ['pump.backend=serial', f'pump.port={args.port or ""}']
    params = load_params(args.scenario, over)
    names = _controllers(args.controllers)
    variants = [c for c in names if c not in graph.CONTROLLER_NODE]
    if variants:
        raise ParameterError(f'--controllers: {", ".join(variants)} run in-process only; in the '
                             'graph use the base controller with --set (e.g. pid.feedback='
                             'estimate)')
    if args.pump == 'serial' and len(names) != 1:
        raise ParameterError('--pump serial drives one physical pump: name one controller')
    if args.live and not 0 < args.live_port <= 65535:
        raise ParameterError(f'--live-port: {args.live_port} is not a TCP port')
    out = _out_dir(args.out)
    env = launcher.ros_env(args.domain_id)
    # the fork server's imports run in its own process while the pre-flight runs here
    spawner = launcher.Spawner(args.spawn, launcher.executables(names, live=args.live), env)
    for c in names:      # pre-flight: a controller that cannot be built fails here, not in a node
        factory.controller(c, params)
    print(f"launching {', '.join(names)} ({params['graph.mode']}) on ROS_DOMAIN_ID="
          f"{env['ROS_DOMAIN_ID']}, discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    live = (args.live_host, args.live_port) if args.live else None
    g = launcher.start(params, names, out, env, live=live, spawn=spawner)
    if live is not None:
        print(f'live view: ws://{live[0]}:{live[1]} (Foxglove: Open connection → Foxglove '
              'WebSocket; layout foxglove/fluid_ros.json)')
    t0 = time.monotonic()
    from fluid_ros.io import report
    report.preload_in_background()          # the figure's import, while the graph runs
    try:
        finished = launcher.wait_for_patients(g, launcher.session_timeout_s(params),
                                              launcher.Progress(g, params))
    except KeyboardInterrupt:
        finished = False
    launcher.stop(g)
    wall = time.monotonic() - t0
    bad = launcher.failures(g)
    if not finished:
        bad.append('session did not finish')
    summary: dict[str, Any] = {'scenario': params['scenario.name'],
                               'seed': params['sensor.seed'], 'mode': params['graph.mode'],
                               'wall_time_s': wall, **truth_and_model(params),
                               'controllers': {}}
    series = {}
    for c in names:
        try:
            rec = records.from_bag(out / c / 'bag')[c]
            summary['controllers'][c] = records.summary(rec, params)
            series[c] = rec.series()
        except (KeyError, RuntimeError, ValueError) as exc:
            bad.append(f'{c}: no usable recording ({exc})')
            continue
        n_steps = round(params['scenario.duration_min'] / params['scenario.control_period_min'])
        if not rec.complete or len(rec.steps) != n_steps:
            bad.append(f'{c}: incomplete recording ({len(rec.steps)} of {n_steps} step records'
                       f'{"" if rec.complete else ", no session end"})')
    write_json(out / 'summary.json', summary)
    if series:
        write_report(series, params, out)
    if summary['controllers']:
        print_summary(summary)
    print(f'wall time {wall:.2f} s; wrote {out}/summary.json, trajectory.csv, figure.png; '
          f'bags in {out}/<controller>/bag')
    for b in bad:
        print(f'fluid-ros launch: FAILED {b}', file=sys.stderr)
    return 1 if bad else 0


def _bag_dirs(paths: Sequence[str]) -> list[Path]:
    """Bags named directly, or every ``<ctrl>/bag`` under a run directory."""
    out: list[Path] = []
    for p in map(Path, paths):
        if (p / 'metadata.yaml').exists() or p.suffix == '.mcap':
            out.append(p)
        elif sorted(p.glob('*/bag')):
            out += sorted(p.glob('*/bag'))
        else:
            raise BagError(f'{p}: neither a bag nor a run directory with <controller>/bag')
    return out


def _params_for(bag_path: Path, given: str | None) -> dict[str, Any]:
    from fluid_ros.io import records
    if given:
        return scenarios.load(given)
    p = records.params_from_bag(bag_path)
    if p is None:
        raise ParameterError(f'{bag_path}: no parameters embedded; pass --params FILE')
    return p


def cmd_report(args: argparse.Namespace) -> int:
    """Summary metrics, trajectory.csv and the figure from recorded bags (graph or in-process)."""
    from fluid_ros.io import records
    bags = _bag_dirs(args.bags)
    out = _out_dir(args.out)
    params = _params_for(bags[0], args.params)
    summary: dict[str, Any] = {'scenario': params['scenario.name'], 'seed': params['sensor.seed'],
                               'bags': [str(b) for b in bags], **truth_and_model(params),
                               'controllers': {}}
    series = {}
    for b in bags:
        for ns, rec in records.from_bag(b).items():
            if len(rec.steps) < 2:
                raise BagError(f'{b}: {len(rec.steps)} step records for {ns}: nothing to report')
            summary['controllers'][ns] = records.summary(rec, params)
            series[ns] = rec.series()
            if not rec.complete:
                print(f'fluid-ros report: WARNING {b}: incomplete recording ({ns}: no session '
                      f'end); metrics over the {len(rec.steps) - 1} periods recorded',
                      file=sys.stderr)
    write_json(out / 'summary.json', summary)
    write_report(series, params, out)
    print_summary(summary)
    print(f'wrote {out}/summary.json, trajectory.csv, figure.png')
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Per-topic differences between two bags (max, RMS, first divergence)."""
    from fluid_ros.io.redrive import compare
    rep = compare(args.bag_a, args.bag_b, args.tol)
    if args.json:
        print(json.dumps(_jsonable(rep)))
        return 0
    w = max([len(t) for t in rep] + [26]) + 2
    print(f"{'topic':<{w}}{'n_a':>6}{'n_b':>6}{'max |diff|':>14}{'rms':>12}"
          f"{'diverges at min':>17}")
    for topic, r in rep.items():
        mx, rms, first = r.get('max_abs_diff'), r.get('rms_diff'), r.get('first_divergence_min')
        print(f"{topic:<{w}}{r['count_a']:>6}{r['count_b']:>6}"
              f"{'' if mx is None else f'{mx:.3e}':>14}{'' if rms is None else f'{rms:.3e}':>12}"
              f"{'' if first is None else f'{first:g}':>17}")
    return 0


def cmd_redrive(args: argparse.Namespace) -> int:
    """Feed a bag's measurements to a controller (open loop); record its commands."""
    from fluid_ros.io.redrive import redrive
    src = _bag_dirs([args.bag])
    if len(src) != 1:
        raise BagError(f'{args.bag}: name one bag (found {len(src)})')
    params = _params_for(src[0], args.params)
    out = _out_dir(args.out)
    res = redrive(src[0], args.controller, params, out / 'bag')
    write_json(out / 'redrive.json', res)
    print(f"redrive {args.controller}: {res['steps']} steps; command vs recorded: max |diff| "
          f"{res['max_abs_diff']:.3e} mL/min, RMS {res['rms_diff']:.3e}, first divergence "
          f"{res['first_divergence_min']} min; wrote {out}/bag, {out}/redrive.json")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """Republish a bag with its timing and /clock (loopback, like ros2 bag play)."""
    from fluid_ros.nodes import replay
    bag = _bag_dirs([args.bag])[0]
    env = launcher.ros_env(args.domain_id)
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                           'FASTDDS_DEFAULT_PROFILES_FILE')})
    ros_args = ['fluid-ros-replay', '--ros-args', '-p', f'replay.bag:={bag}',
                '-p', f'replay.rate:={float(args.rate)}']
    if args.topics:
        ros_args += ['-p', 'replay.topics:=[' + ','.join(f"'{t}'" for t in args.topics) + ']']
    ros_args += ['-p', f"replay.namespace:='{args.namespace}'",
                 '-p', f'replay.force:={str(args.into_live).lower()}']
    print(f"replaying {bag} at {args.rate}x under {args.namespace or '/'} on ROS_DOMAIN_ID="
          f"{env['ROS_DOMAIN_ID']}")
    return replay.main(ros_args)


def cmd_bag_recover(args: argparse.Namespace) -> int:
    """Rescue an unfinished recording (e.g. after SIGKILL) into a complete bag."""
    from fluid_ros.io import bag
    counts = bag.recover(args.bag, args.out)
    print(f'recovered {sum(counts.values())} messages on {len(counts)} topics into {args.out}')
    return 0


def cmd_trial(args: argparse.Namespace) -> int:
    """A virtual-patient cohort × controllers: patients.csv, trial.json, figures, report.html.

    Patient i draws its parameters from SeedSequence(--seed, spawn_key=(i,)): the same on
    any machine, executor or --jobs. --resume finishes an interrupted trial without
    redoing finished patients; --patient N reruns one patient in-process and writes its
    parameter file (fluid-ros simulate --scenario FILE reproduces it).
    """
    from fluid_ros.run import cohort as cohort_mod
    from fluid_ros.run import trial
    co = cohort_mod.load(args.cohort)           # a bad cohort file fails before any output
    names = _controllers(args.controllers)
    if args.patients < 1:
        raise ParameterError('--patients: must be at least 1')
    out = _out_dir(args.out)
    if args.patient is not None:
        params = co.sample(args.seed, args.patient)
        path = out / f'patient-{args.patient}.yaml'
        path.write_text(scenarios.render_yaml(
            params, header=f'cohort {co.name}, trial seed {args.seed}, patient {args.patient}'),
            encoding='utf-8')
        rec = trial.run_patient(args.patient, params, names)
        for c, r in rec['results'].items():
            print(f"patient {args.patient} {c}: {r['status']} final_error_pct "
                  f"{r.get('final_error_pct')} total_volume_ml {r.get('total_volume_ml')}")
        print(f'wrote {path}')
        return 0
    meta = {'cohort': co.name, 'cohort_source': co.source, 'patients': args.patients,
            'seed': args.seed, 'controllers': names}
    meta_path = out / 'trial-meta.json'
    if (out / trial.JOURNAL).exists():
        if not args.resume:
            raise ParameterError(f'{out}: holds a trial; --resume to finish it, or a new --out')
        old = json.loads(meta_path.read_text(encoding='utf-8'))
        if old != meta:
            raise ParameterError(f'--resume: {out} holds a different trial ({old})')
    else:
        write_json(meta_path, meta)
    t0 = time.monotonic()
    client = None
    if args.scheduler:
        executor, client = trial.dask_executor(args.scheduler)
    else:
        executor = trial.local_executor(args.jobs)
    from tqdm import tqdm
    done_before = len(trial.repair_journal(out / trial.JOURNAL))
    bar = tqdm(total=args.patients, initial=done_before, unit='patient', desc=co.name,
               disable=None, file=sys.stderr)
    try:
        trial.run(co, range(args.patients), names, args.seed, out, executor, bar.update)
    except KeyboardInterrupt:
        bar.close()
        print(f'interrupted: {len(trial.repair_journal(out / trial.JOURNAL))} of '
              f'{args.patients} patients recorded in {out}; finish with --resume',
              file=sys.stderr)
        executor.shutdown(wait=False, cancel_futures=True)
        return 130
    finally:
        bar.close()
    executor.shutdown(wait=True)
    if client is not None:
        client.close()
    wall = time.monotonic() - t0
    result, figs = trial.aggregate(out, co.name, args.patients, args.seed, names, wall)
    result['wall_s'] = wall
    write_json(out / 'trial.json', result)
    from fluid_ros.io import trial_report
    trial_report.write(result, figs, co.base['scenario.target_bv_ml'],
                       co.base['scenario.control_period_min'], out)
    for c, r in result['controllers'].items():
        print(f"{c}: {r['completed']} completed, {r['failed_patients']} failed; within ±2 % "
              f"at the end {100 * r['within_2pct_final']:.1f} %; failed solves "
              f"{r['failed_solves']}")
    print(f'wall time {wall:.1f} s; wrote {out}/trial.json, patients.csv, report.html')
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argparse tree (also used by the docs test)."""
    ap = argparse.ArgumentParser(prog='fluid-ros', description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest='verb', required=True, metavar='VERB')

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument('--scenario', default='paper',
                       help='scenario name in config/ or a parameter YAML path (default: paper)')
        p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                       help='override one parameter, e.g. --set rhc.n_nodes=30 (repeatable)')

    p = sub.add_parser('simulate', help='in-process closed loop (RHC and/or PID)',
                       description=cmd_simulate.__doc__)
    common(p)
    p.add_argument('--controllers', default='rhc,pid', help='comma list of rhc,pid')
    p.add_argument('--out', default='out', help='output directory (default: out)')
    p.add_argument('--seed', type=seed, default=None,
                   help='noise seed 0..2^31-1 (default: sensor.seed)')
    p.add_argument('--bag', default=None, metavar='DIR',
                   help='also record each run as DIR/<controller>/bag (same format as launch)')
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser('ocp', help='one open-loop RBF-Galerkin solve, or --convergence',
                       description=cmd_ocp.__doc__)
    common(p)
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--convergence', action='store_true', help='fidelity and cost versus N')
    p.add_argument('--nodes', type=int, default=None, help='number of nodes N')
    spec = scenarios.SPEC_BY_NAME                 # one list of choices: the schema's
    p.add_argument('--rbf', choices=spec['rhc.rbf'].choices)
    p.add_argument('--node-family', dest='node_family', choices=spec['rhc.node_family'].choices)
    p.add_argument('--epsilon', type=float, default=None, help='shape parameter (default: guard)')
    p.add_argument('--solver', choices=spec['rhc.solver'].choices,
                   help='daqp (default, QP), qpoases (QP, CasADi) or ipopt (same '
                   'transcription as an NLP)')
    p.set_defaults(func=cmd_ocp)

    p = sub.add_parser('launch', help='the ROS 2 node graph, one loop per controller',
                       description=cmd_launch.__doc__)
    common(p)
    p.add_argument('--controllers', default='rhc,pid', help='comma list of rhc,pid')
    p.add_argument('--mode', choices=('lockstep', 'paced'), default=None,
                   help='lockstep (deterministic, default) or paced at --rate')
    p.add_argument('--rate', type=float, default=None, help='paced: real-time factor')
    p.add_argument('--out', default='out/launch', help='output directory')
    p.add_argument('--domain-id', type=domain_id, default=None,
                   help='ROS_DOMAIN_ID 0-101 (default: $ROS_DOMAIN_ID or a fresh one)')
    p.add_argument('--pump', choices=('simulated', 'serial'), default=None,
                   help="pump backend (default: the scenario's pump.backend)")
    p.add_argument('--port', default=None, help='serial device for --pump serial')
    p.add_argument('--spawn', choices=launcher.SPAWN_MODES, default=launcher.DEFAULT_SPAWN,
                   help='node start-up: fork them from one fork server that imported the '
                   'node modules once, or exec a fresh interpreter each (default '
                   f'{launcher.DEFAULT_SPAWN})')
    p.add_argument('--live', action='store_true',
                   help='serve the running graph to Foxglove (WebSocket; msg_docs/live.md)')
    p.add_argument('--live-port', type=int, default=8765, help='--live: TCP port (8765)')
    p.add_argument('--live-host', default='127.0.0.1',
                   help='--live: address to bind (127.0.0.1: this machine only)')
    p.set_defaults(func=cmd_launch)

    p = sub.add_parser('report', help='metrics and figure from bags',
                       description=cmd_report.__doc__)
    p.add_argument('bags', nargs='+', help='bag directories, or a run directory')
    p.add_argument('--out', default='out/report', help='output directory')
    p.add_argument('--params', default=None, help="parameter file (default: the bag's own)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser('compare', help='differences between two bags',
                       description=cmd_compare.__doc__)
    p.add_argument('bag_a')
    p.add_argument('bag_b')
    p.add_argument('--tol', type=float, default=1e-9, help='divergence threshold')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser('redrive', help='open-loop controller on a recorded session',
                       description=cmd_redrive.__doc__)
    p.add_argument('bag')
    p.add_argument('--controller', choices=('rhc', 'pid'), required=True)
    p.add_argument('--params', default=None, help="parameter file (default: the bag's own)")
    p.add_argument('--out', default='out/redrive')
    p.set_defaults(func=cmd_redrive)

    p = sub.add_parser('replay', help='republish a bag with /clock',
                       description=cmd_replay.__doc__)
    p.add_argument('bag')
    p.add_argument('--rate', type=float, default=1.0, help='time scale (default 1.0)')
    p.add_argument('--topics', nargs='*', default=None, help='only these topics')
    p.add_argument('--namespace', default='/replay',
                   help="prefix for every replayed topic (default /replay; '' = as recorded)")
    p.add_argument('--into-live', action='store_true',
                   help='replay even if a live loop listens on the topics (the pump still '
                        'obeys only its controller)')
    p.add_argument('--domain-id', type=domain_id, default=None)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser('bag-recover', help='rescue an unfinished recording',
                       description=cmd_bag_recover.__doc__)
    p.add_argument('bag', help='the damaged bag (directory or .mcap)')
    p.add_argument('out', help='new bag directory to create')
    p.set_defaults(func=cmd_bag_recover)

    p = sub.add_parser('trial', help='a virtual-patient cohort (local pool or Dask)',
                       description=cmd_trial.__doc__)
    p.add_argument('--cohort', default='nominal',
                   help='cohort name in config/cohorts/ or a cohort YAML path')
    p.add_argument('--patients', type=int, default=100, help='cohort size N (default: 100)')
    p.add_argument('--controllers', default='rhc,pid', help='comma list (first − second '
                   'is the paired difference)')
    p.add_argument('--seed', type=seed, default=0, help='trial seed (default: 0)')
    p.add_argument('--jobs', type=int, default=max(1, os.cpu_count() or 1),
                   help='local worker processes (default: all cores)')
    p.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                   help='run on this Dask distributed scheduler instead of a local pool')
    p.add_argument('--out', default='out/trial', help='output directory (default: out/trial)')
    p.add_argument('--resume', action='store_true', help='finish an interrupted trial')
    p.add_argument('--patient', type=int, default=None, metavar='N',
                   help='rerun patient N only and write its parameter file')
    p.set_defaults(func=cmd_trial)
    return ap


def seed(text: str) -> int:
    """Argparse type: a noise seed in sensor.seed's range."""
    try:
        return scenarios.SPEC_BY_NAME['sensor.seed'].validate(int(text))
    except (ValueError, ParameterError) as exc:
        raise argparse.ArgumentTypeError(f'{text!r}: {exc}') from None


def domain_id(text: str) -> int:
    """Argparse type: a ROS domain id in graph.DOMAIN_ID_RANGE."""
    from fluid_ros import graph
    try:
        return graph.check_domain_id(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fluid-ros`` console script."""
    from fluid_ros import blas
    blas.single_thread()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ParameterError, BagError) as exc:
        print(f'fluid-ros {args.verb}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:            # e.g. ENOSPC while writing summary.json or figure.png
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'fluid-ros {args.verb}: error: {where}{exc.strerror or exc} (nothing more '
              'was written)', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130

