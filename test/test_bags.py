"""Recordings: rosbag2 compatibility, replay, redrive, crash safety, bad files, bags/."""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import fluid_ros_cli, wait_until
from rosutil import (
    Nodes,
    env_for,
    fresh_domain,
    heartbeats,
    params_file,
    ros_context,
    spin_until,
    timed,
)

from fluid_ros import graph
from fluid_ros.io import bag, records, run_bag
from fluid_ros.io.compare import compare
from fluid_ros.run import scenarios

ROOT = Path(__file__).resolve().parents[1]
DATA_TOPICS = ['patient/blood_volume', 'patient/blood_volume_true', 'patient/hemorrhage_rate',
               'infusion_rate/command', 'pump/infusion_rate', 'pump/infused_volume']


# The record layouts as msg_docs/topics.md documents them (written out here, not imported:
# the bag must match the contract, not whatever records.py says).
RECORD_LAYOUT = {
    'patient/step': ['t_min', 'true_bv_ml', 'measured_bv_ml', 'delivered_ml_min',
                     'hemorrhage_ml_min', 'plasma_ml', 'rbc_ml', 'hematocrit',
                     'hemoglobin_g_dl', 'interstitial_gain_ml', 'urine_ml',
                     'cardiac_output_l_min', 'map_mmhg', 'sample_time_min', 'sample_value'],
    'patient/session_end': ['t_min', 'true_bv_ml', 'infused_ml', 'session_wall_s', 'exit_code'],
    'controller/decision': ['t_min', 'command_ml_min', 'status', 'compute_time_ms',
                            'measurement_ml', 'accepted', 'estimate_bv_ml',
                            'estimate_loss_ml_min', 'urgent', 'plan_fidelity_ml',
                            'solve_time_ms', 'solver_failed', 'backup_solve', 'sample_lost'],
}


# ... and their types: our message package's, as msg_docs/topics.md names them
RECORD_TYPES = {'patient/step': 'fluid_ros_interfaces/msg/PatientStep',
                'patient/session_end': 'fluid_ros_interfaces/msg/SessionEnd',
                'controller/decision': 'fluid_ros_interfaces/msg/ControllerDecision',
                'controller/plan': 'fluid_ros_interfaces/msg/ControllerPlan',
                'controller/estimate': 'fluid_ros_interfaces/msg/ControllerEstimate',
                'patient/sample': 'fluid_ros_interfaces/msg/SensorSample'}
MSG_DIR = ROOT / 'fluid_ros_interfaces' / 'msg'


def oracle_store():
    """The Kilted typestore of rosbags plus our types, learnt from our .msg files alone."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    for f in MSG_DIR.glob('*.msg'):
        store.register(get_types_from_msg(f.read_text(), f'fluid_ros_interfaces/msg/{f.stem}'))
    return store


def typed_records(path: Path) -> dict[str, list[dict[str, float]]]:
    """The record topics of a bag, decoded by rosbags by field name, as {relative topic: [fields]}.

    Each must carry its fluid_ros_interfaces type, with the contract's fields in order.
    """
    from rosbags.highlevel import AnyReader
    out: dict[str, list[dict[str, float]]] = {}
    with AnyReader([path], default_typestore=oracle_store()) as rd:
        for con, _, raw in rd.messages():
            rel = next((r for r in RECORD_LAYOUT if con.topic.endswith('/' + r)), None)
            if rel is None:
                continue
            assert con.msgtype == RECORD_TYPES[rel], (con.topic, con.msgtype)
            msg = rd.deserialize(raw, con.msgtype)
            fields = [f for f, t in type(msg).__annotations__.items()
                      if not str(t).startswith('ClassVar')]      # (constants are ClassVars)
            assert fields == RECORD_LAYOUT[rel], con.topic
            out.setdefault(rel, []).append({f: float(getattr(msg, f)) for f in RECORD_LAYOUT[rel]})
    return out


def no_yaml_aliases(text: str) -> bool:
    """True if a YAML document uses no anchors and no aliases (yaml's own event stream)."""
    return not any(isinstance(e, yaml.AliasEvent) or getattr(e, 'anchor', None)
                   for e in yaml.parse(text))


def same(a, b, what):
    """Equal to float precision (None, e.g. never settled, must match None)."""
    if a is None or b is None:
        assert a is b, what
    else:
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), what


@pytest.fixture(scope='module')
def graph_bags(lockstep_run):
    r, out = lockstep_run
    assert r.returncode == 0, r.stdout + r.stderr
    return out


@pytest.fixture(scope='module')
def inproc_bags(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    r = fluid_ros_cli(['simulate', '--scenario', 'paper-noise', '--out', str(out),
                       '--bag', str(out / 'bags')])
    assert r.returncode == 0, r.stderr
    return out / 'bags'


@pytest.mark.ros
@pytest.mark.parametrize('ctrl', ['rhc', 'pid'])
def test_graph_bag_reads_with_rosbags_and_mcap(graph_bags, ctrl):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    path = graph_bags / ctrl / 'bag'
    counts: dict[str, int] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as rd:
        for con, _, raw in rd.messages():
            rd.deserialize(raw, con.msgtype)            # every message decodes
            counts[con.topic] = counts.get(con.topic, 0) + 1
        qos = {con.topic: con.ext.offered_qos_profiles[0] for con in rd.connections}
        hashes = {con.topic: con.digest for con in rd.connections}
    ns = f'/{ctrl}/'
    expected = {ns + t for t in DATA_TOPICS + list(RECORD_LAYOUT)} | {'/diagnostics'}
    if ctrl == 'rhc':
        expected |= {ns + 'controller/plan', ns + 'controller/estimate'}
    assert set(counts) == expected
    assert counts[ns + 'patient/blood_volume'] == 60
    assert counts[ns + 'patient/blood_volume_true'] == 61
    assert counts[ns + 'infusion_rate/command'] == 60
    assert counts[ns + 'pump/infusion_rate'] == 61      # + the stop at the session end
    assert counts[ns + 'patient/step'] == counts[ns + 'controller/decision'] == 60
    assert counts[ns + 'patient/session_end'] == 1
    assert counts['/diagnostics'] >= 5          # node health: at least one per node
    for t in expected - {'/diagnostics'}:
        # (depth is not part of DDS discovery: offered profiles report 0, as ros2 bag's do)
        assert qos[t].reliability.name == 'RELIABLE' and qos[t].durability.name == 'VOLATILE'
    assert qos['/diagnostics'].durability.name == 'TRANSIENT_LOCAL'
    assert all(h.startswith('RIHS01_') for h in hashes.values())
    # mcap's own reader with chunk CRCs checked agrees
    mc: dict[str, int] = {}
    for m in bag.read(path, validate_crcs=True):
        mc[m.topic] = mc.get(m.topic, 0) + 1
    assert mc == counts


@pytest.mark.ros
@pytest.mark.parametrize('ctrl', ['rhc', 'pid'])
def test_metadata_yaml_matches_the_mcap(graph_bags, ctrl):
    from mcap.reader import make_reader
    path = graph_bags / ctrl / 'bag'
    info = bag.info(path)
    assert info['version'] == bag.ROSBAG2_VERSION and info['storage_identifier'] == 'mcap'
    times, counts = [], {}
    with open(bag.mcap_file(path), 'rb') as fh:
        reader = make_reader(fh)
        for _, ch, msg in reader.iter_messages():
            times.append(msg.log_time)
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
        rosbag2 = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        profile = reader.get_header().profile
    assert profile == 'ros2'
    assert info['message_count'] == sum(counts.values())
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == counts
    assert info['starting_time']['nanoseconds_since_epoch'] == min(times)
    assert info['duration']['nanoseconds'] == max(times) - min(times)
    assert info['relative_file_paths'] == [bag.mcap_file(path).name]
    assert yaml.safe_load(rosbag2[0].metadata['serialized_metadata'])['message_count'] == \
        info['message_count']
    # log times are sim time: the session spans 60 min
    assert max(times) - min(times) == pytest.approx(60 * 60e9, abs=1e6)


@pytest.mark.ros
@pytest.mark.parametrize('ctrl', ['rhc', 'pid'])
def test_in_process_bag_equals_graph_bag(graph_bags, inproc_bags, ctrl):
    rep = compare(graph_bags / ctrl / 'bag', inproc_bags / ctrl / 'bag')
    for t in DATA_TOPICS:
        assert rep[t]['count_a'] == rep[t]['count_b'], t
        assert rep[t]['max_abs_diff'] <= 1e-6, t
    assert rep['/diagnostics']['count_a'] >= 5 and rep['/diagnostics']['count_b'] == 0
    # the typed records agree field by field (times measured on the machine excepted)
    a = typed_records(graph_bags / ctrl / 'bag')
    b = typed_records(inproc_bags / ctrl / 'bag')
    assert {k: len(v) for k, v in a.items()} == {k: len(v) for k, v in b.items()}
    for rel in ('patient/step', 'controller/decision'):
        for ra, rb in zip(a[rel], b[rel]):
            for k in ('t_min', 'true_bv_ml', 'measured_bv_ml', 'delivered_ml_min',
                      'command_ml_min', 'status', 'estimate_bv_ml', 'plan_fidelity_ml'):
                if k in ra:
                    assert ra[k] == pytest.approx(rb[k], abs=1e-6, nan_ok=True), (rel, k)
    (ea,), (eb,) = a['patient/session_end'], b['patient/session_end']
    for k in ('t_min', 'true_bv_ml', 'infused_ml'):      # the last period's volume included
        assert ea[k] == pytest.approx(eb[k], abs=1e-6), k


REPORT_KEYS = ('final_bv_ml', 'overshoot_pct', 'settling_time_min', 'iae_ml_min', 'mdpe_pct',
               'mdape_pct', 'wobble_pct', 'divergence_pct_per_h', 'total_volume_ml',
               'peak_rate_ml_min', 'first_dose_ml_min', 'bound_violations')


def assert_report_matches(bags: list[Path], inproc_bags: Path, out: Path) -> None:
    """``fluid-ros report`` on ``bags`` gives the in-process run's summary."""
    r = fluid_ros_cli(['report', *map(str, bags), '--out', str(out)])
    assert r.returncode == 0, r.stderr
    got = json.loads((out / 'summary.json').read_text())['controllers']
    want = json.loads((inproc_bags.parent / 'summary.json').read_text())['controllers']
    for ctrl in ('rhc', 'pid'):
        for k in REPORT_KEYS:
            same(got[ctrl][k], want[ctrl][k], (ctrl, k))
        assert got[ctrl]['status_counts'] == want[ctrl]['status_counts']


@pytest.mark.ros
def test_report_on_a_graph_bag_gives_the_in_process_summary(graph_bags, inproc_bags, tmp_path):
    """``fluid-ros report`` on the typed records of a graph bag = the in-process run."""
    assert_report_matches([graph_bags / 'rhc' / 'bag', graph_bags / 'pid' / 'bag'], inproc_bags,
                          tmp_path)


def _check_rosbag2_like(path: Path) -> None:
    from mcap.reader import make_reader
    ts = oracle_store()
    text = (path / 'metadata.yaml').read_text()
    assert no_yaml_aliases(text), path
    meta = yaml.safe_load(text)['rosbag2_bagfile_information']
    for t in meta['topics_with_message_count']:
        tm = t['topic_metadata']
        assert tm['type_description_hash'] == ts.hash_rihs01(tm['type']), (path, tm['name'])
    with open(bag.mcap_file(path), 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        for ch in summary.channels.values():
            assert no_yaml_aliases(ch.metadata['offered_qos_profiles']), (path, ch.topic)
            schema = summary.schemas[ch.schema_id]
            assert ch.metadata['topic_type_hash'] == ts.hash_rihs01(schema.name), ch.topic
        embedded = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert no_yaml_aliases(embedded[0].metadata['serialized_metadata'])


def test_in_process_bags_carry_only_typed_records(inproc_bags):
    """No Float64MultiArray left: every record topic has its message type (RECORD_TYPES)."""
    from rosbags.highlevel import AnyReader
    for c in ('rhc', 'pid'):
        with AnyReader([inproc_bags / c / 'bag'], default_typestore=oracle_store()) as rd:
            types = {con.topic.split('/', 2)[2]: con.msgtype for con in rd.connections}
        assert 'std_msgs/msg/Float64MultiArray' not in types.values()
        want = {k: v for k, v in RECORD_TYPES.items() if k in types}
        assert set(want) >= set(RECORD_LAYOUT) and {k: types[k] for k in want} == want


def test_in_process_and_example_bags_are_rosbag2_like(inproc_bags):
    """No YAML anchors/aliases (rosbag2 writes none); every type hash = rosbags' RIHS01."""
    examples = [ROOT / 'bags' / s / c / 'bag' for s in ('paper', 'paper-noise')
                for c in ('rhc', 'pid')]
    for d in [inproc_bags / c / 'bag' for c in ('rhc', 'pid')] + examples:
        _check_rosbag2_like(d)


@pytest.mark.ros
def test_graph_bags_are_rosbag2_like(graph_bags):
    """As above for the recorder's bags: the hashes rclpy reported equal rosbags' own."""
    for c in ('rhc', 'pid'):
        _check_rosbag2_like(graph_bags / c / 'bag')


def test_redrive_reproduces_the_recorded_commands(inproc_bags, tmp_path):
    for ctrl in ('rhc', 'pid'):
        r = fluid_ros_cli(['redrive', str(inproc_bags / ctrl / 'bag'), '--controller', ctrl,
                           '--out', str(tmp_path / ctrl)])
        assert r.returncode == 0, r.stderr
        res = json.loads((tmp_path / ctrl / 'redrive.json').read_text())
        assert res['steps'] == 60 and res['max_abs_diff'] <= 1e-9
        assert res['first_divergence_min'] is None
    # a different controller on the same recording diverges at once, and says when
    r = fluid_ros_cli(['redrive', str(inproc_bags / 'rhc' / 'bag'), '--controller', 'pid',
                       '--out', str(tmp_path / 'x')])
    res = json.loads((tmp_path / 'x' / 'redrive.json').read_text())
    assert res['first_divergence_min'] == 0.0 and res['max_abs_diff'] > 1.0


def test_report_from_bags_matches_the_simulator(inproc_bags, tmp_path):
    assert_report_matches([inproc_bags], inproc_bags, tmp_path)
    assert (tmp_path / 'figure.png').stat().st_size > 10000


@pytest.mark.parametrize('scenario,d', [
    ('paper', ROOT / 'bags' / 'paper'), ('paper-noise', ROOT / 'bags' / 'paper-noise'),
    # recorded before fluid_ros_interfaces: records as Float64MultiArray, labelled dims
    ('paper-noise', ROOT / 'test' / 'data' / 'multiarray-bags' / 'paper-noise'),
    # older still: the 5-field step record, no ``fields`` dim, its parameters
    ('paper-noise', ROOT / 'test' / 'data' / 'older-bags' / 'paper-noise')])
def test_example_bags_are_readable_and_reproduce_their_summary(scenario, d, tmp_path):
    for ctrl in ('rhc', 'pid'):
        assert bag.mcap_file(d / ctrl / 'bag').stat().st_size < 1_000_000
    stored = json.loads((d / 'summary.json').read_text())['controllers']
    for ctrl in ('rhc', 'pid'):
        rec = records.from_bag(d / ctrl / 'bag')[ctrl]
        p = run_bag.params_from_bag(d / ctrl / 'bag')
        assert p['scenario.name'] == scenario
        got = records.summary(rec, p)
        keys = ['final_bv_ml', 'iae_ml_min', 'mdape_pct', 'total_volume_ml',
                'first_dose_ml_min', 'bound_violations', 'settling_time_min']
        for k in keys + (['plan_fidelity_ml'] if ctrl == 'rhc' else []):
            same(got[k], stored[ctrl][k], (ctrl, k))


@pytest.mark.ros
def test_replay_into_a_fresh_graph_reproduces_the_messages(inproc_bags, tmp_path):
    d = fresh_domain()
    src = inproc_bags / 'rhc' / 'bag'
    out = tmp_path / 'replayed'
    rec = subprocess.Popen([sys.executable, '-m', 'fluid_ros.nodes', 'recorder', '--ros-args',
                            '-r', '__ns:=/rhc', '-p', 'use_sim_time:=true',
                            '-p', f'recorder.output_dir:={out}',
                            '-p', 'recorder.wait_for_loop:=false'], env=env_for(d),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with ros_context(d) as (node, ex):      # the recorder is up: it reads every topic
            want = {t if t.startswith('/') else f'/rhc/{t}' for t in graph.RECORDED}

            def listening() -> bool:
                return all(any(i.node_name == 'recorder' for i in
                               node.get_subscriptions_info_by_topic(t)) for t in want)
            assert spin_until(ex, listening, 60), rec.stdout
        # as recorded ('' namespace): only a recorder listens, so no live loop is hit
        r = fluid_ros_cli(['replay', str(src), '--rate', '300', '--namespace', '',
                           '--domain-id', str(d)],
                          env_for(d), timeout=120)         # 60 sim-min in 12 s
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=20)
    assert rec.returncode == 0
    rep = compare(src, out)
    for t in DATA_TOPICS + ['controller/plan', 'controller/estimate']:
        assert rep[t]['count_b'] == rep[t]['count_a'], t
    for t in DATA_TOPICS:
        assert rep[t]['max_abs_diff'] == 0.0, t
    # original timing: each replayed sample's log time (sim, from the replayed /clock) falls
    # in its own control period, in order; how close within it depends on the machine's
    # load at ×300 (a sample 53 ms of wall late is 16 s of sim): bench/, not here. Order
    # and values are exact above.
    a = [m.log_time_ns for m in bag.read(src, {'/rhc/patient/blood_volume'})]
    b = [m.log_time_ns for m in bag.read(out, {'/rhc/patient/blood_volume'})]
    assert np.max(np.abs(np.array(a) - np.array(b))) / 60e9 < 1.0
    assert np.all(np.diff(b) > 0)


def _kill_the_recorder(tmp: Path, flush_s: float, rate: float, phase: float) -> float:
    """One paced loop with a recorder, SIGKILLed mid-run: wall seconds of BV samples lost.

    Lost: seen by a probe before the kill, missing from the rescued bag.
    """
    d = fresh_domain()
    p = params_file(tmp, graph__mode='paced', graph__real_time_factor=rate,
                    graph__expect_recorder=True)
    out = tmp / 'bag'
    nodes = Nodes(tmp, d)
    nodes.start('recorder', p, extra=('-p', f'recorder.output_dir:={out}',
                                      '-p', f'recorder.flush_period_s:={flush_s}'))
    nodes.start_loop(p)
    try:
        with ros_context(d) as (node, ex):
            seen = timed(node, '/t/patient/blood_volume')
            assert spin_until(ex, lambda: len(seen) >= 6, 60), nodes.log('patient')
            spin_until(ex, lambda: False, phase * flush_s)  # stimulus: kill into a chunk
            t_kill = time.monotonic()
            nodes.procs['recorder'].send_signal(signal.SIGKILL)
            nodes.procs['recorder'].wait(10)
    finally:
        nodes.stop_all()
    # the unfinished file is refused with a pointer to the rescue command ...
    with pytest.raises(bag.BagError, match='bag-recover'):
        list(bag.read(out))
    r = fluid_ros_cli(['bag-recover', str(out), str(tmp / 'rescued')])
    assert r.returncode == 0, r.stderr
    got = [m.msg.data for m in bag.read(tmp / 'rescued', {'/t/patient/blood_volume'})]
    # ... which keeps every sample up to the lost tail, in order (the probe may have joined
    # after the first samples, the recorder did not)
    values = [v for _, v in seen]
    # where the probe's first sample sits in the bag: the first place the two sequences agree
    # on (a value can repeat, e.g. the BV before the first dose arrives)
    start = next((i for i in range(len(got)) if got[i:i + 3] == values[:len(got[i:i + 3])]),
                 None)
    assert start is not None, (got[:5], values[:5])
    kept = got[start:]
    assert kept == values[:len(kept)]
    before_kill = [t for t, _ in seen if t <= t_kill]
    if len(kept) >= len(before_kill):
        return 0.0
    return t_kill - before_kill[len(kept)]      # the oldest sample that was lost


@pytest.mark.ros
@pytest.mark.slow
def test_sigkill_of_the_recorder_loses_only_a_tail(tmp_path):
    """A recorder SIGKILLed into a chunk: the rescued bag is the session's samples, in order.

    3 kills at varied phases of the default flush period (_kill_the_recorder checks the
    prefix). Finding: one kill in 5 lost more than the documented 1 s; how much a kill loses
    (one flush period + its 50 ms timer) is wall time, measured by bench/bench_recorder.py.
    """
    losses = []
    for trial in range(3):
        tmp = tmp_path / f'kill{trial}'
        tmp.mkdir()
        losses.append(_kill_the_recorder(tmp, flush_s=1.0, rate=120.0, phase=0.1 + 0.4 * trial))
    print(f'recorder SIGKILL, flush period 1 s: lost {[round(x, 3) for x in losses]} s '
          '(bound: bench/bench_recorder.py)')


def test_truncated_corrupted_and_missing_bags_give_clear_errors(tmp_path):
    good = ROOT / 'bags' / 'paper' / 'rhc' / 'bag'
    trunc = tmp_path / 'trunc'
    shutil.copytree(good, trunc)
    f = bag.mcap_file(trunc)
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    corrupt = tmp_path / 'corrupt'
    shutil.copytree(good, corrupt)
    f = bag.mcap_file(corrupt)
    from mcap.reader import make_reader
    with open(f, 'rb') as fh:                 # where the first chunk is, by the mcap library
        chunk = make_reader(fh).get_summary().chunk_indexes[0]
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2
    b = bytearray(f.read_bytes())
    for i in range(mid, mid + 64):                       # inside a message chunk
        b[i] ^= 0xFF
    f.write_bytes(bytes(b))
    for path, match in ((trunc, 'truncated'), (corrupt, 'corrupted'),
                        (tmp_path / 'nope', 'no such bag')):
        with pytest.raises(bag.BagError, match=match):
            list(bag.read(path))
        r = fluid_ros_cli(['report', str(path), '--out', str(tmp_path / 'r')])
        assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr


def _hostile_bags(tmp: Path) -> dict[str, Path]:
    """The damaged bags of the safety review, made from a good example bag."""
    good = ROOT / 'bags' / 'paper' / 'rhc' / 'bag'
    out = {}
    out['ten_bytes'] = tmp / 'ten'
    shutil.copytree(good, out['ten_bytes'])
    bag.mcap_file(out['ten_bytes']).write_bytes(b'\x89MCAP0\r\nxx')
    out['mcap_is_a_dir'] = tmp / 'dir'
    out['mcap_is_a_dir'].mkdir()
    shutil.copy(good / 'metadata.yaml', out['mcap_is_a_dir'])
    (out['mcap_is_a_dir'] / 'bag_0.mcap').mkdir()
    out['lying_metadata'] = tmp / 'lying'
    shutil.copytree(good, out['lying_metadata'])
    meta = out['lying_metadata'] / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    doc['rosbag2_bagfile_information']['topics_with_message_count'][0]['message_count'] += 7
    meta.write_text(yaml.safe_dump(doc))
    out['random_bytes'] = tmp / 'random.mcap'
    out['random_bytes'].write_bytes(np.random.default_rng(0).bytes(5000))
    return out


@pytest.mark.parametrize('kind, match', [
    ('ten_bytes', 'MCAP|nothing|no complete message'), ('mcap_is_a_dir', 'not a regular file'),
    ('lying_metadata', 'disagrees with the MCAP'), ('random_bytes', 'not an MCAP file')])
@pytest.mark.parametrize('verb', ['report', 'redrive', 'bag-recover', 'compare'])
def test_hostile_bags_give_one_line_and_exit_2(tmp_path, kind, match, verb):
    path = _hostile_bags(tmp_path)[kind]
    args = {'report': ['report', str(path), '--out', str(tmp_path / 'r')],
            'redrive': ['redrive', str(path), '--controller', 'rhc', '--out',
                        str(tmp_path / 'r')],
            'bag-recover': ['bag-recover', str(path), str(tmp_path / 'rec')],
            'compare': ['compare', str(path), str(ROOT / 'bags' / 'paper' / 'rhc' / 'bag')]}
    r = fluid_ros_cli(args[verb])
    if verb == 'bag-recover' and kind == 'lying_metadata':
        # recover ignores metadata.yaml and rebuilds it from the MCAP's own records
        assert r.returncode == 0, r.stderr
        assert bag.info(tmp_path / 'rec')            # the rebuilt metadata tells the truth
        return
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and 'Traceback' not in r.stderr, r.stderr
    assert re.search(match, lines[0]), r.stderr


def test_recorder_refuses_unwritable_or_existing_output(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    busy = tmp_path / 'busy'
    busy.mkdir()
    (busy / 'something').write_text('x')
    for target, match in ((blocker / 'bag', 'cannot create bag'), (busy, 'not empty')):
        r = subprocess.run([sys.executable, '-m', 'fluid_ros.nodes', 'recorder', '--ros-args',
                            '-p', f'recorder.output_dir:={target}'],
                           env=env_for(fresh_domain()), capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2 and match in r.stderr and 'Traceback' not in r.stderr


def test_disk_full_is_a_clear_error(tmp_path):
    import errno

    class FullDisk:
        def __init__(self, fh):
            self.fh = fh

        def write(self, b):
            raise OSError(errno.ENOSPC, 'No space left on device')

        def __getattr__(self, name):
            return getattr(self.fh, name)
    w = bag.BagWriter(tmp_path / 'b', flush_period_s=3600)
    w.add_topic('/x', 'std_msgs/msg/Float64')
    w.write('/x', b'\x00\x01\x00\x00' + bytes(8), 0)
    w._mcap._Writer__stream = FullDisk(w._fh)   # the stream mcap writes into
    with pytest.raises(bag.BagError, match='No space left'):
        w.flush()


def test_parameters_are_embedded_and_validated():
    p = run_bag.params_from_bag(ROOT / 'bags' / 'paper-noise' / 'rhc' / 'bag')
    assert p == scenarios.load('paper-noise')


@pytest.mark.ros
def test_a_recorder_behind_a_burst_loses_nothing(tmp_path, monkeypatch):
    """Finding (CI): 55 of 60 step records in a lockstep bag, the session end present.

    A keep-last reader drops the oldest samples once its executor is more than ``depth``
    (100) behind — an fsync or a starved CPU in the recorder, while ~10 nodes of two loops
    share /diagnostics. Here the recorder's executor is held back on purpose while 10x
    that depth arrives; every message must be in the bag, counted by the mcap library.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from mcap.reader import make_reader
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    from fluid_ros.nodes.recorder import RecorderNode

    n = 1000
    out = tmp_path / 'bag'
    domain = fresh_domain()
    for k, v in env_for(domain).items():
        monkeypatch.setenv(k, v)
    ctx = rclpy.Context()
    rclpy.init(args=['recorder', '--ros-args', '-r', '__ns:=/t', '-p',
                     f'recorder.output_dir:={out}', '-p', 'recorder.wait_for_loop:=false'],
               context=ctx, domain_id=domain)
    try:
        rec = RecorderNode(context=ctx)
        src = rclpy.create_node('patient', namespace='/t', context=ctx)
        diag = src.create_publisher(DiagnosticArray, c.DIAGNOSTICS, c.QOS_DIAG)
        data = src.create_publisher(Float64, c.MEASURED_BV, c.QOS_DATA)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(rec)
        # polled, not spun: the recorder's executor must not run before the burst
        assert wait_until(lambda: min(diag.get_subscription_count(),
                                      data.get_subscription_count()) >= 1, 60), \
            'the recorder never matched'
        for i in range(n):                      # the recorder's executor does not run here
            diag.publish(DiagnosticArray(status=[DiagnosticStatus(name='t/patient',
                                                                  message=f'step {i}')]))
            data.publish(Float64(data=float(i)))
        seen = spin_until(ex, lambda: sum(t.count for t in rec.writer.topics.values())
                          >= 2 * n, 20)
        rec.last_words()
    finally:
        rclpy.shutdown(context=ctx)
    counts: dict[str, int] = {}
    with open(out / 'bag_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == {'/diagnostics': n, '/t/patient/blood_volume': n}, (seen, counts)


def test_compare_diffs_the_typed_records_field_by_field():
    a, b = ROOT / 'bags' / 'paper' / 'rhc' / 'bag', ROOT / 'bags' / 'paper-noise' / 'rhc' / 'bag'
    rep = compare(a, b)
    ra, rb = typed_records(a), typed_records(b)             # rosbags, independently
    for rel, field in (('patient/step', 'measured_bv_ml'), ('patient/step', 't_min'),
                       ('controller/decision', 'command_ml_min')):
        want = max(abs(x[field] - y[field]) for x, y in zip(ra[rel], rb[rel]))
        assert rep[f'{rel}.{field}']['max_abs_diff'] == pytest.approx(want, abs=1e-12)
        assert rep[f'{rel}.{field}']['count_a'] == len(ra[rel]) == 60
    assert rep['patient/step.t_min']['first_divergence_min'] is None
    assert rep['patient/step.measured_bv_ml']['first_divergence_min'] == 0.0


# Every writer of a loop's own nodes (nodes/patient.py, pump.py, controller.py), written out:
# node → [(topic, its type: F Float64, S String, else the record's RECORD_TYPES key)].
LOOP_WRITERS = {           # node: (topic, type) of every loop topic it writes
    'patient': [('patient/blood_volume', 'F'), ('patient/blood_volume_true', 'F'),
                ('patient/hemorrhage_rate', 'F'), ('patient/step', 'R'),
                ('patient/session_end', 'R')],
    'pump': [('pump/infusion_rate', 'F'), ('pump/infused_volume', 'F')],
    'controller': [('infusion_rate/command', 'F'), ('controller/plan', 'R'),
                   ('controller/estimate', 'R'), ('controller/decision', 'R'),
                   ('controller/target_ack', 'S')],
}


def loop_peers(patient, ex) -> dict:
    """The loop's nodes played by the test: ``patient`` and a pump and a controller beside it."""
    import rclpy
    peers = {'patient': patient}
    for name in ('pump', 'controller'):
        peers[name] = rclpy.create_node(name, namespace='/t', context=patient.context)
        ex.add_node(peers[name])
    return peers


@pytest.mark.ros
@pytest.mark.parametrize('late', ['controller/decision', 'patient/step', 'controller/plan'])
def test_the_recorder_arms_only_once_every_loop_writer_is_matched(tmp_path, late):
    """The recorder waits for every writer of the loop before the chain's last link.

    CI lost a session's first 3 of 180 decisions: the recorder had armed (subscribed the true
    BV, on which the patient starts) before it matched the controller's decision writer (DDS
    discovers each writer on its own). Here one writer of the loop comes late.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64, String

    from fluid_ros.nodes import common as c
    from fluid_ros.nodes.type_supports import RECORDS
    d = fresh_domain()
    nodes = Nodes(tmp_path, d)
    nodes.start('recorder', params_file(tmp_path),
                extra=('-p', f'recorder.output_dir:={tmp_path / "bag"}'))
    try:
        with ros_context(d, 'patient', '/t') as (patient, ex):
            peers = loop_peers(patient, ex)

            types = {'F': Float64, 'S': String}

            def writers(only_late: bool) -> list:
                return [peers[name].create_publisher(
                    types.get(kind) or RECORDS[RECORD_TYPES[topic]], topic,
                    c.QOS_COMMAND if topic == 'infusion_rate/command' else c.QOS_DATA)
                    for name, ts in LOOP_WRITERS.items() for topic, kind in ts
                    if (topic == late) == only_late]

            def armed() -> bool:
                return any(i.node_name == 'recorder' for i in
                           patient.get_subscriptions_info_by_topic('/t/patient/blood_volume_true'))

            pubs = writers(only_late=False)
            pubs += [node.create_publisher(DiagnosticArray, '/diagnostics', c.QOS_DIAG)
                     for node in peers.values()]
            # the recorder has matched every writer but the late one (the writers' own view)
            assert spin_until(ex, lambda: all(p.get_subscription_count() >= 1 for p in pubs
                                              if not p.topic_name.endswith('_true')), 30), \
                nodes.log('recorder')
            # A negative wait, the one left: the recorder publishes no heartbeat, so no event
            # marks its checks; 2 s is 40 of its 20 Hz checks (under load fewer: a weaker
            # test then, never a false failure)
            spin_until(ex, lambda: False, 2.0)
            assert not armed(), f'armed without {late}'
            pubs += writers(only_late=True)
            assert spin_until(ex, armed, 30), nodes.log('recorder')
            for node in (peers['pump'], peers['controller']):
                node.destroy_node()
    finally:
        nodes.stop_all()
    assert nodes.procs['recorder'].returncode == 0, nodes.log('recorder')


@pytest.mark.ros
def test_the_patient_waits_for_its_recorder_before_it_leaves(tmp_path):
    """After the session end the patient stays while its recorder has not finished.

    Up to nodes/common.REPAIR_S (3.5 s), one Fast DDS heartbeat period: a lost
    sample is repaired only at the writer's next heartbeat, and a patient that left after
    0.5 s lost a bag's last step records and session end (seen once). The recorder is
    frozen (SIGSTOP) mid-session here, as a starved one; any other reader is waited for at
    most LINGER_S (0.5 s), which is what the patient gave every reader before.

    Told by events, not by the test's clock: the patient's own heartbeats (1 Hz, its
    executor) stamped after its session end — a patient that lingers 3.5 s publishes 3,
    one that left at LINGER_S at most 1 — and then its exit (the bound is a failure bound).
    """
    from fluid_ros.nodes import common as c
    from fluid_ros_interfaces.msg import SessionEnd
    d = fresh_domain()
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=60.0,
                    scenario__duration_min=6.0, graph__expect_recorder=True)
    nodes = Nodes(tmp_path, d)
    nodes.start('recorder', p, extra=('-p', f'recorder.output_dir:={tmp_path / "bag"}'))
    nodes.start_loop(p)
    try:
        with ros_context(d) as (node, ex):
            seen = timed(node, '/t/patient/blood_volume')
            beats = heartbeats(node, 't/patient: simulation')
            ends: list[int] = []                 # the session end's stamp [ns], the patient's
            node.create_subscription(SessionEnd, '/t/patient/session_end',
                                     lambda m, info: ends.append(info['source_timestamp']),
                                     c.QOS_DATA)
            assert spin_until(ex, lambda: len(seen) >= 2, 60), nodes.log('patient')
            nodes.procs['recorder'].send_signal(signal.SIGSTOP)

            def after_end() -> int:
                return sum(t > ends[0] for t in beats)
            try:
                assert spin_until(ex, lambda: bool(ends), 60), nodes.log('patient')
                # ≥ 2, not 3: a starved executor may skip a beat; one that left at LINGER_S
                # sends ≤ 1 (then this waits out its failure bound)
                spin_until(ex, lambda: after_end() >= 2, 60)
                assert spin_until(ex, lambda: nodes.procs['patient'].poll() is not None, 60)
            finally:
                nodes.procs['recorder'].send_signal(signal.SIGCONT)
    finally:
        nodes.stop_all()
    assert nodes.procs['patient'].returncode == 0, nodes.log('patient')
    assert after_end() >= 2, (after_end(), nodes.log('patient'))


@pytest.mark.ros
def test_a_session_bag_waits_for_a_late_step_record(tmp_path):
    """The recorder closes a session's bag only once its patient's step records are all in.

    CI closed a session bag with 50 of 60 step records: a reliable sample lost on its way
    held the rest of its writer's samples until the writer's next heartbeat (Fast DDS: 3 s),
    while the recorder closed the bag after 0.5 s of quiet; the late ten went into the next
    patient's bag. Here the loop is played by the test (patient, pump, controller named as
    the graph names them): session 0's end says 5 periods, 2 step records are held back past
    the next session's start. The recorder must not answer that start before they come, and
    they must be in session 0's bag (read back by rosbags), not session 1's.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64, String

    from fluid_ros.io import record_schema as rs
    from fluid_ros.nodes import common as c
    from fluid_ros.nodes.recorder import loop_writers
    from fluid_ros.nodes.type_supports import RECORDS
    from fluid_ros.run import schema, sessions
    n = 5
    base = schema.validate({'scenario.duration_min': float(n), 'graph.mode': 'lockstep'})
    sfile = tmp_path / 'sessions.jsonl'
    sessions.write(sfile, [(0, base), (1, base)])
    p = params_file(tmp_path, scenario__duration_min=float(n), graph__mode='lockstep',
                    graph__sessions_file=str(sfile))
    loop = scenarios.load_file(p)
    starts = [sessions.start_message(s, 2) for s in sessions.load(sfile, loop)]
    d = fresh_domain()
    nodes = Nodes(tmp_path, d)
    nodes.start('recorder', p, extra=('-p', f'recorder.output_dir:={tmp_path / "bags"}',
                                      '-p', f'recorder.params_file:={p}'))
    types = {'std_msgs/msg/Float64': Float64, 'std_msgs/msg/String': String, **RECORDS}
    try:
        with ros_context(d, 'patient', '/t') as (patient, ex):
            peers = loop_peers(patient, ex)
            kinds = {t.name: types.get(t.type_name) for t in graph.TOPICS}
            pubs = {topic: peers['patient' if 'patient' in who else 'pump' if 'pump' in who
                               else 'controller'].create_publisher(
                kinds[topic], topic, c.QOS_COMMAND if topic == graph.COMMAND else c.QOS_DATA)
                for topic, who in loop_writers(loop)}
            pubs[graph.TRUE_BV] = patient.create_publisher(Float64, graph.TRUE_BV, c.QOS_DATA)
            diags = [node.create_publisher(DiagnosticArray, '/diagnostics', c.QOS_DIAG)
                     for node in peers.values()]
            ready: list[float] = []
            answers = patient.create_subscription(Float64, graph.RECORDER_READY,
                                                  lambda m: ready.append(m.data), c.QOS_DATA)
            for pub in diags:
                pub.publish(DiagnosticArray())

            def send(topic: str, value: object) -> None:
                if isinstance(value, dict):             # a record's fields
                    pubs[topic].publish(kinds[topic](**value))
                else:
                    pubs[topic].publish(kinds[topic](data=value))

            def session(k: int, held: int) -> list:
                """Session k's records, the last ``held`` step records held back."""
                t0 = k * 1000.0
                steps = [rs.step_record(t0 + i, 5000.0, 5000.0, 10.0, 0.0) for i in range(n)]
                for i in range(n):
                    send(graph.TRUE_BV, 5000.0 - i)
                    if i < n - held:
                        send(graph.STEP, steps[i])
                    send(graph.COMMAND, 10.0)
                    send(graph.DECISION, rs.record(rs.DECISION_FIELDS, {'t_min': t0 + i}))
                    send(graph.DELIVERED, 10.0)
                    send(graph.INFUSED, 10.0 * (i + 1))
                send(graph.TRUE_BV, 4990.0)
                send(graph.DELIVERED, 0.0)
                send(graph.INFUSED, 10.0 * n)
                send(graph.SESSION_END, rs.end_record(float(n), 4990.0, 10.0 * n, 0.1))
                return steps[n - held:]

            assert spin_until(ex, lambda: pubs[graph.TRUE_BV].get_subscription_count() >= 1
                              and answers.get_publisher_count() >= 1, 30), nodes.log('recorder')
            send(graph.SESSION_START, starts[0])
            assert spin_until(ex, lambda: 0.0 in ready, 30), nodes.log('recorder')
            late = session(0, held=2)
            send(graph.SESSION_START, starts[1])
            # A negative wait: 1.5 s is three times the 0.5 s of quiet after which the
            # recorder closed the bag before (under load it checks less often: a weaker test
            # then, never a false failure)
            spin_until(ex, lambda: 1.0 in ready, 1.5)
            assert 1.0 not in ready, 'session 0 closed with 2 step records missing'
            for rec in late:
                send(graph.STEP, rec)
            assert spin_until(ex, lambda: 1.0 in ready, 30), nodes.log('recorder')
            session(1, held=0)
            assert spin_until(ex, lambda: nodes.procs['recorder'].poll() is not None, 30), \
                nodes.log('recorder')
    finally:
        nodes.stop_all()
    assert nodes.procs['recorder'].returncode == 0, nodes.log('recorder')
    for k in (0, 1):
        steps = typed_records(tmp_path / 'bags' / f'session-{k:05d}')['patient/step']
        assert [s['t_min'] for s in steps] == [k * 1000.0 + i for i in range(n)], k
