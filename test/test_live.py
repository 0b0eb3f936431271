"""The live view: a real Foxglove WebSocket client against a running graph; the layout file.

The client is written from the Foxglove WebSocket protocol's spec (subprotocol
``foxglove.sdk.v1``): JSON ``serverInfo`` / ``advertise`` / ``subscribe``, binary message
data = opcode 0x01, uint32 subscription id, uint64 log time, payload (here JSON).
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from rosutil import env_for, fresh_domain

from fluid_ros.io import live, records

ROOT = Path(__file__).resolve().parents[1]
SUBPROTOCOL = 'foxglove.sdk.v1'
OP_MESSAGE_DATA = 0x01


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


async def foxglove_client(port: int, topics: list[str], want: int,
                          timeout_s: float) -> tuple[dict, dict, dict[str, list[dict]]]:
    """Connect, subscribe ``topics`` as they are advertised, collect ``want`` messages each.

    Counted: messages in the session (a sim time stamp); the pump's reports before the
    first clock have ``t_min: null``.
    """
    import websockets
    t0 = time.monotonic()
    while True:
        try:
            ws = await websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                          max_size=None)
            break
        except OSError:         # not listening yet: no event says when, so poll
            assert time.monotonic() - t0 < timeout_s, 'the live view never listened'
            await asyncio.sleep(0.2)
    info: dict = {}
    channels: dict[int, dict] = {}
    subs: dict[int, str] = {}
    got: dict[str, list[dict]] = {t: [] for t in topics}
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        while not all(sum(m['t_min'] is not None for m in v) >= want for v in got.values()):
            left = timeout_s - (time.monotonic() - t0)
            assert left > 0, {t: len(v) for t, v in got.items()}
            frame = await asyncio.wait_for(ws.recv(), left)
            if isinstance(frame, str):
                op = json.loads(frame)
                if op['op'] == 'serverInfo':
                    info = op
                elif op['op'] == 'advertise':
                    new = []
                    for ch in op['channels']:
                        channels[ch['id']] = ch
                        if ch['topic'] in topics and ch['topic'] not in subs.values():
                            subs[len(subs) + 1] = ch['topic']
                            new.append({'id': len(subs), 'channelId': ch['id']})
                    if new:
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': new}))
            elif frame[0] == OP_MESSAGE_DATA:
                sub_id, _log_time = struct.unpack_from('<IQ', frame, 1)
                got[subs[sub_id]].append(json.loads(frame[13:]))
    return info, channels, got


@pytest.mark.ros
def test_live_view_serves_the_values_the_bag_records(tmp_path):
    port, d = free_port(), fresh_domain()
    out = tmp_path / 'run'
    # 600 periods: a 60-period lockstep session is over in about 0.5 s, and a client that
    # connected a little late under load found the server closing (CI, stop 21)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'fluid_ros.cli', 'launch', '--scenario', 'paper-noise',
         '--set', 'scenario.duration_min=600', '--controllers', 'rhc', '--mode', 'lockstep',
         '--out', str(out), '--domain-id', str(d), '--live', '--live-port', str(port)],
        env=env_for(d), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    topics = ['/rhc/patient/blood_volume', '/rhc/pump/infusion_rate']
    try:
        info, channels, got = asyncio.run(foxglove_client(port, topics, 10, 120))
    finally:
        stdout, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, stdout
    assert 'live view: ws://127.0.0.1:' in stdout
    assert info['name'] == 'fluid_ros'
    advertised = {ch['topic']: ch for ch in channels.values()}
    for t in topics + ['/rhc/patient/step', '/rhc/controller/decision', '/rhc/pump/state']:
        assert advertised[t]['encoding'] == 'json'
        schema = json.loads(advertised[t]['schema'])
        assert schema['type'] == 'object' and schema['properties']
    # the values the client decoded equal the bag's records at the same sim time
    rec = records.from_bag(out / 'rhc' / 'bag')['rhc']
    steps = {round(s['t_min'], 6): s for s in rec.steps}
    for topic, field in ((topics[0], 'measured_bv_ml'), (topics[1], 'delivered_ml_min')):
        stamped = [m for m in got[topic] if m['t_min'] is not None]
        matched = [m for m in stamped if round(m['t_min'], 6) in steps]
        assert len(matched) >= 10, (topic, stamped[:5])
        for m in matched:
            assert m['data'] == steps[round(m['t_min'], 6)][field], (topic, m)


def test_sim_timeline_stamps_by_publication_not_arrival():
    tl = live.SimTimeline()
    assert tl.at(5) is None
    tl.note(300, 2.0)               # the clock for t = 2 arrives first ...
    tl.note(100, 1.0)               # ... then the one for t = 1
    assert tl.at(150) == 1.0        # a value published between them belongs to t = 1
    assert tl.at(300) == 2.0 and tl.at(10**9) == 2.0
    assert tl.at(99) is None


# msg_docs/topics.md: a record's first fields (the rest NaN here)
STEP = ['t_min', 'true_bv_ml', 'measured_bv_ml', 'delivered_ml_min', 'hemorrhage_ml_min']


def multi_array(labels: list[str], data: list[float]) -> SimpleNamespace:
    """A record as bags recorded before fluid_ros_interfaces hold it (labelled dims)."""
    return SimpleNamespace(layout=SimpleNamespace(dim=[SimpleNamespace(label=x) for x in labels]),
                           data=data)


def test_record_and_plan_payloads_by_field_name():
    from fluid_ros_interfaces.msg import ControllerPlan, PatientStep
    nan = float('nan')
    rest = {k: nan for k in PatientStep.get_fields_and_field_types() if k not in STEP}
    step = PatientStep(**dict(zip(STEP, [1.0, 2.0, nan, 4.0, 5.0])), **rest)
    p = live.record_payload('patient/step', step)
    assert {k: p[k] for k in STEP} == {'t_min': 1.0, 'true_bv_ml': 2.0, 'measured_bv_ml': None,
                                       'delivered_ml_min': 4.0, 'hemorrhage_ml_min': 5.0}
    assert set(p) == set(PatientStep.get_fields_and_field_types())    # every field, by name
    json.dumps(p, allow_nan=False)          # valid JSON: NaN became null
    with pytest.raises(ValueError):
        live.record_payload('patient/step', SimpleNamespace(t_min=1.0))   # fields missing
    plan = live.plan_payload(ControllerPlan(t0_min=10.0, dt_min=0.5, u_ml_min=[1.0, 2.0],
                                            bv_pred_ml=[4000.0, 4001.0]))
    assert plan['t_min'] == [10.0, 10.5] and plan['u_ml_min'] == [1.0, 2.0]
    assert plan['bv_pred_ml'] == [4000.0, 4001.0]
    with pytest.raises(ValueError):
        live.plan_payload(ControllerPlan(t0_min=10.0, dt_min=0.5, u_ml_min=[1.0],
                                         bv_pred_ml=[4000.0, 4001.0]))


@pytest.mark.parametrize('labels', [STEP + ['fields'], STEP], ids=['layout', 'older-layout'])
def test_records_and_plans_of_older_bags_still_read_and_refuse_wrong_layouts(labels):
    p = live.record_payload('patient/step', multi_array(labels, [1.0, 2.0, float('nan'), 4.0,
                                                                 5.0]))
    assert {k: p[k] for k in STEP} == {'t_min': 1.0, 'true_bv_ml': 2.0, 'measured_bv_ml': None,
                                       'delivered_ml_min': 4.0, 'hemorrhage_ml_min': 5.0}
    with pytest.raises(ValueError):
        live.record_payload('patient/step', multi_array(STEP[::-1] + labels[5:], [1.0] * 5))
    with pytest.raises(ValueError):
        live.record_payload('patient/step', multi_array(labels, [1.0] * 4))
    plan_labels = ['header', 'u_ml_min', 'bv_pred_ml'] + (['values'] if labels != STEP else [])
    plan = live.plan_payload(multi_array(plan_labels, [10.0, 0.5, 2.0, 1.0, 2.0, 4000.0, 4001.0]))
    assert plan['t_min'] == [10.0, 10.5] and plan['u_ml_min'] == [1.0, 2.0]
    assert plan['bv_pred_ml'] == [4000.0, 4001.0]
    with pytest.raises(ValueError):
        live.plan_payload(multi_array(['header'], [10.0, 0.5, 3.0, 1.0]))


def test_the_layout_file_plots_channels_the_live_view_serves():
    doc = json.loads((ROOT / 'foxglove' / 'fluid_ros.json').read_text())
    served = live.schemas('rhc')
    paths = [p['value'] for cfg in doc['configById'].values() for p in cfg.get('paths', [])]
    paths += [cfg['topicPath'] for cfg in doc['configById'].values() if 'topicPath' in cfg]
    assert len(paths) >= 10
    for path in paths:
        topic, _, field = path.partition('.')
        assert topic in served, path
        if field:
            assert field.split('[')[0] in served[topic]['properties'], path
    kinds = {k.split('!')[0] for k in doc['configById']}
    assert {'Plot', 'StateTransitions'} <= kinds

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(node['second'])
    assert sorted(leaves(doc['layout'])) == sorted(doc['configById'])
