"""fluid_ros_interfaces built from scratch as the set-up builds it, and every message round-trip.

The package is built by ``scripts/build-interfaces.sh`` into a fresh prefix; a child process
that imports it from there publishes one message of every type through rclpy over DDS, gets
it back, and records it into a bag; rosbags reads that bag by field name with types it
learns from our .msg files alone (no fluid_ros import), and the bag's type hashes are the
ones rosidl generated at build time.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import env_for, fresh_domain

ROOT = Path(__file__).resolve().parents[1]
MSG_DIR = ROOT / 'fluid_ros_interfaces' / 'msg'
PKG = 'fluid_ros_interfaces'


def msg_fields(text: str) -> list[tuple[str, str]]:
    """(type, name) of each field of a .msg text: the ROS 2 interface grammar's field lines.

    One field per line, ``type name [default]``; ``#`` starts a comment; a line whose name is
    followed by ``=`` is a constant, not a field.
    """
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        typ, rest = line.split(None, 1)
        if '=' in rest:
            continue
        out.append((typ, rest.split()[0]))
    return out


def sample_value(typ: str, i: int) -> object:
    """A distinct value of field i for its type (so a swapped field shows)."""
    base = re.sub(r'\[.*\]$', '', typ)
    value = {'float64': i + 0.25, 'bool': i % 2 == 1, 'uint8': i % 3,
             'int32': -i - 1}[base]
    return [value, value * 2, value + 1000.5] if typ.endswith('[]') else value


EXPECTED = {f.stem: {name: sample_value(typ, i) for i, (typ, name) in
                     enumerate(msg_fields(f.read_text()))} for f in sorted(MSG_DIR.glob('*.msg'))}

CHILD = r"""
import json, sys, time
from pathlib import Path
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
import fluid_ros_interfaces, fluid_ros_interfaces.msg as M
from fluid_ros.io import bag

prefix, out, expected = sys.argv[1], Path(sys.argv[2]), json.loads(sys.argv[3])
assert fluid_ros_interfaces.__file__.startswith(prefix), fluid_ros_interfaces.__file__
rclpy.init()
node = rclpy.create_node('interfaces_probe')
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
got = {}
pubs = {}
for name in expected:
    cls = getattr(M, name)
    node.create_subscription(cls, f'/t/{name}', lambda m, n=name: got.setdefault(n, m), qos)
    pubs[name] = node.create_publisher(cls, f'/t/{name}', qos)
deadline = time.monotonic() + 60
while any(p.get_subscription_count() == 0 for p in pubs.values()):
    rclpy.spin_once(node, timeout_sec=0.05)
    assert time.monotonic() < deadline, 'no match'
for name, values in expected.items():
    pubs[name].publish(getattr(M, name)(**values))
while len(got) < len(expected):
    rclpy.spin_once(node, timeout_sec=0.05)
    assert time.monotonic() < deadline, f'received only {sorted(got)}'
w = bag.BagWriter(out)
for i, (name, msg) in enumerate(sorted(got.items())):
    topic = f'/t/{name}'
    w.add_topic(topic, f'fluid_ros_interfaces/msg/{name}', bag.QOS_DATA)
    w.write(topic, serialize_message(msg), (i + 1) * 10**9)
w.close()
print(json.dumps({n: {k: (list(v) if not isinstance(v, (bool, int, float)) else v)
                      for k, v in ((f, getattr(m, f)) for f in expected[n])}
                  for n, m in got.items()}))
node.destroy_node()
rclpy.shutdown()
"""


@pytest.fixture(scope='module')
def prefix(tmp_path_factory) -> Path:
    """The package built from scratch by the set-up's own script, into an empty prefix."""
    p = tmp_path_factory.mktemp('interfaces_prefix')
    r = subprocess.run(['bash', str(ROOT / 'scripts' / 'build-interfaces.sh'), sys.prefix,
                        str(p)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return p


def test_the_build_installs_an_ament_prefix(prefix):
    share = prefix / 'share' / PKG
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    assert (share / 'package.xml').read_text() == (ROOT / PKG / 'package.xml').read_text()
    for f in MSG_DIR.glob('*.msg'):
        assert (share / 'msg' / f.name).read_text() == f.read_text(), f.name
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    assert sorted(p.name for p in (site / PKG / 'msg').glob('_*.py') if p.name != '__init__.py') \
        == sorted(f'_{re.sub(r"(?<!^)(?=[A-Z])", "_", n).lower()}.py' for n in EXPECTED)


def test_every_message_round_trips_through_rclpy_and_a_bag_rosbags_reads_by_name(prefix,
                                                                                  tmp_path):
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    env = env_for(fresh_domain())
    env['PYTHONPATH'] = os.pathsep.join([str(site), str(ROOT)])
    env['LD_LIBRARY_PATH'] = os.pathsep.join([str(prefix / 'lib'), env.get('LD_LIBRARY_PATH', '')])
    env['AMENT_PREFIX_PATH'] = str(prefix)
    out = tmp_path / 'bag'
    r = subprocess.run([sys.executable, '-c', CHILD, str(prefix), str(out), json.dumps(EXPECTED)],
                       env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert json.loads(r.stdout.splitlines()[-1]) == EXPECTED        # through DDS and back

    # rosbags, with only our .msg files: no fluid_ros, no ROS install
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    for f in MSG_DIR.glob('*.msg'):
        store.register(get_types_from_msg(f.read_text(), f'{PKG}/msg/{f.stem}'))
    seen = {}
    with Reader(out) as reader:
        for con in reader.connections:
            name = con.msgtype.rsplit('/', 1)[1]
            generated = json.loads((prefix / 'share' / PKG / 'msg' / f'{name}.json').read_text())
            assert con.digest == generated['type_hashes'][0]['hash_string'], name
        for con, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, con.msgtype)
            name = con.msgtype.rsplit('/', 1)[1]
            seen[name] = {k: (v.tolist() if hasattr(v, 'tolist') else v)
                          for k, v in ((k, getattr(msg, k)) for k in EXPECTED[name])}
    assert seen == EXPECTED
