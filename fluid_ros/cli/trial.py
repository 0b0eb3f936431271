"""``fluid-ros trial``: a virtual-patient cohort × controllers (local pool or Dask).

Patient i draws its parameters from SeedSequence(--seed, spawn_key=(i,)): the same on any
machine, executor or --jobs. --resume finishes an interrupted trial without redoing
finished patients; --patient N reruns one patient in-process and writes its parameter
file (fluid-ros simulate --scenario FILE reproduces it). --through-graph runs the patients
as sessions of the real nodes (io/graph_trial.py), built-in and outside controllers alike.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from fluid_ros import graph
from fluid_ros.cli.common import (
    controllers,
    controllers_argument,
    domain_id,
    external_controllers,
    loop_set_argument,
    loop_sets,
    out_dir,
    seed,
    set_values,
    write_json,
)
from fluid_ros.errors import ParameterError
from fluid_ros.run import cohort, scenarios, trial

HELP = 'a virtual-patient cohort (local pool or Dask)'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('--cohort', default='nominal',
                   help='cohort name in config/cohorts/ or a cohort YAML path')
    p.add_argument('--patients', type=int, default=100, help='cohort size N (default: 100)')
    controllers_argument(p, 'comma list (first − second is the paired difference)')
    p.add_argument('--seed', type=seed, default=0, help='trial seed (default: 0)')
    p.add_argument('--jobs', type=int, default=max(1, os.cpu_count() or 1),
                   help='local worker processes (default: all cores)')
    p.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                   help='run on this Dask distributed scheduler instead of a local pool')
    p.add_argument('--patients-per-task', type=int, default=0, metavar='K',
                   help='patients per executor task, journaled when it ends (default 0: 1 on '
                        'a local pool, half the workers on Dask; msg_docs/trial.md)')
    p.add_argument('--out', default='out/trial', help='output directory (default: out/trial)')
    p.add_argument('--resume', action='store_true', help='finish an interrupted trial')
    p.add_argument('--patient', type=int, default=None, metavar='N',
                   help='rerun patient N only and write its parameter file')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help="set a parameter on the cohort's base for every patient (a design "
                        'sweep, e.g. --set sensor.noise=none); not one the cohort draws')
    p.add_argument('--through-graph', action='store_true',
                   help='run the patients as sessions of the ROS 2 node graph (lockstep, one '
                        'loop per controller, processes reused), not in-process')
    p.add_argument('--controller', action='append', default=[], metavar='NAME=CMD',
                   help='--through-graph: an outside controller node as the loop NAME, as in '
                        'fluid-ros launch (msg_docs/controller_contract.md; repeatable)')
    loop_set_argument(p)
    p.add_argument('--domain-id', type=domain_id, default=None,
                   help='--through-graph: ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or a fresh one)')


def _loops(args: argparse.Namespace) -> list[str]:
    """The controllers (in-process) or the graph's loops (--through-graph); refusals first."""
    args.external = external_controllers(args.controller)
    args.loop_params = {}
    if not args.through_graph:
        if args.external or args.domain_id is not None or args.loop_set:
            raise ParameterError('--controller, --loop-set and --domain-id need '
                                 '--through-graph')
        return controllers(args.controllers)
    ours = controllers(args.controllers)            # beside any outside controller
    variants = [c for c in ours if c not in graph.CONTROLLER_NODE]
    if variants:
        raise ParameterError(f'--through-graph: {", ".join(variants)} run in-process only')
    if None in args.external.values():
        raise ParameterError('--through-graph: NAME=wait is for fluid-ros launch; give the '
                             "controller's command line")
    if args.scheduler or args.resume or args.patient is not None \
            or args.patients_per_task:
        raise ParameterError('--through-graph: runs on this machine, from the start (no '
                             '--scheduler, --resume, --patient or --patients-per-task)')
    args.loop_params = loop_sets(args.loop_set, ours + list(args.external))
    return ours + list(args.external)


def _one_patient(co: cohort.Cohort, args: argparse.Namespace, names: list[str],
                 out: Path) -> int:
    """--patient N: rerun it in-process and write its parameter file."""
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


def _check_resume(out: Path, meta: dict[str, Any], resume: bool) -> None:
    """A trial directory holds one trial: --resume must name the same one."""
    meta_path = out / 'trial-meta.json'
    if (out / trial.JOURNAL).exists():
        if not resume:
            raise ParameterError(f'{out}: holds a trial; --resume to finish it, or a new --out')
        old = json.loads(meta_path.read_text(encoding='utf-8'))
        if old != meta:
            raise ParameterError(f'--resume: {out} holds a different trial ({old})')
    else:
        write_json(meta_path, meta)


def _run_cohort(co: cohort.Cohort, args: argparse.Namespace, names: list[str],
                out: Path) -> None:
    """Every patient not yet in the journal, with a progress bar (KeyboardInterrupt passes)."""
    client = None
    if args.scheduler:
        executor, client = trial.dask_executor(args.scheduler)
        workers = sum(client.nthreads().values())
    else:
        executor, workers = trial.local_executor(args.jobs), args.jobs
    # Auto: one patient per task where the client keeps up (a local pool: ~6,600 patients/s
    # here), so each is journaled as it ends; on Dask a task costs the client and scheduler
    # ~4 ms, so tasks of workers/2 patients (bench/bench_trial.py's client ceiling)
    k = args.patients_per_task or (max(1, workers // 2) if client is not None else 1)
    in_flight = max(64, 4 * workers * k)    # every worker busy, tasks queued behind it
    from tqdm import tqdm
    done_before = len(trial.repair_journal(out / trial.JOURNAL))
    bar = tqdm(total=args.patients, initial=done_before, unit='patient', desc=co.name,
               disable=None, file=sys.stderr)
    try:
        trial.run(co, range(args.patients), names, args.seed, out, executor, bar.update,
                  max_in_flight=in_flight, patients_per_task=k)
    except KeyboardInterrupt:
        if client is None:
            trial.stop_local_workers(executor)     # exit now, not after the running patients
            executor.shutdown(wait=False, cancel_futures=True)
        else:
            executor.shutdown(wait=False)          # Dask's: cancels its futures (no keyword)
            client.close()
        raise
    finally:
        bar.close()
    executor.shutdown(wait=True)
    if client is not None:
        client.close()


def _run_through_graph(co: cohort.Cohort, args: argparse.Namespace, names: list[str],
                       out: Path) -> None:
    """The patients as sessions of the node graph (io/graph_trial.py); failures to stderr."""
    from tqdm import tqdm

    from fluid_ros.graph import spawn
    from fluid_ros.io import graph_trial
    env = spawn.ros_env(args.domain_id)
    print(f"through the graph: {', '.join(names)} (lockstep) on ROS_DOMAIN_ID="
          f"{env['ROS_DOMAIN_ID']}, discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}",
          file=sys.stderr)
    bar = tqdm(total=args.patients, unit='patient', desc=co.name, disable=None,
               file=sys.stderr)
    try:
        bad = graph_trial.run(co, range(args.patients), names, args.seed, out, env,
                              args.external, bar.update, args.loop_params)
    finally:
        bar.close()
    for b in bad:
        print(f'fluid-ros trial: FAILED {b}', file=sys.stderr)
    args.graph_failures = bad


def _interrupted(out: Path, patients: int, through_graph: bool = False) -> int:
    """The one message of an interrupted trial, wherever it was: exit status 130."""
    done = len(trial.repair_journal(out / trial.JOURNAL))
    if through_graph:
        print(f'interrupted: {done} of {patients} patients recorded in {out} (their session '
              'bags in graph/); a trial through the graph does not resume: run it again with '
              'a new --out', file=sys.stderr)
        return 130
    left = ' (it reruns no patient)' if done >= patients else ''
    print(f'interrupted: {done} of {patients} patients recorded in {out}; finish with '
          f'--resume{left}', file=sys.stderr)
    return 130


def run(args: argparse.Namespace) -> int:
    """A virtual-patient cohort × controllers: patients.csv, trial.json, figures, report.html."""
    co = cohort.load(args.cohort, set_values(args.set))   # a bad cohort fails before any output
    names = _loops(args)
    if args.patients < 1:
        raise ParameterError('--patients: must be at least 1')
    if not 0 <= args.patients_per_task <= 1000:
        raise ParameterError('--patients-per-task: must be in [0, 1000] (0: auto)')
    if args.scheduler:
        trial.require_dask()                # before anything is written
    out = out_dir(args.out)
    if args.patient is not None:
        return _one_patient(co, args, names, out)
    # Interrupted anywhere from here on (patients, aggregation, report): 130 and the resume
    # hint. The journal is complete up to its last whole line, and a resume redoes only what
    # is missing: the patients not in it, then the whole aggregation and report.
    try:
        _check_resume(out, {'cohort': co.name, 'cohort_source': co.source,
                            'patients': args.patients, 'seed': args.seed,
                            'controllers': names, 'set': sorted(args.set),
                            **({'loop_set': sorted(args.loop_set)} if args.loop_set else {})},
                      args.resume)
        return _trial(co, args, names, out)
    except KeyboardInterrupt:
        return _interrupted(out, args.patients, args.through_graph)


def _trial(co: cohort.Cohort, args: argparse.Namespace, names: list[str], out: Path) -> int:
    """The patients, then the aggregates, figures and report."""
    t0 = time.monotonic()
    if args.through_graph:
        _run_through_graph(co, args, names, out)
    else:
        _run_cohort(co, args, names, out)
    wall = time.monotonic() - t0
    result, figs = trial.aggregate(out, co.name, args.patients, args.seed, names, wall)
    result['wall_s'] = wall
    write_json(out / 'trial.json', result)
    from fluid_ros.io import trial_report
    trial_report.write(result, figs, co.base['scenario.target_bv_ml'],
                       co.base['scenario.control_period_min'], out)
    for c, r in result['controllers'].items():
        print(f"{c}: {r['completed']} completed, {r['failed_patients']} failed; within ±2 / 5 "
              f"/ 10 % at the end {100 * r['within_2pct_final']:.1f} / "
              f"{100 * r['within_5pct_final']:.1f} / {100 * r['within_10pct_final']:.1f} %; "
              f"failed solves {r['failed_solves']}")
    print(f'wall time {wall:.1f} s; wrote {out}/trial.json, patients.csv, report.html')
    return 1 if getattr(args, 'graph_failures', None) else 0
