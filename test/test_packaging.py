"""The package as a ROS 2 user gets it: colcon build, ros2-run lookup, launch file."""

from __future__ import annotations

import ast
import os
import py_compile
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import env_for, fresh_domain, ros_context, spin_until

from fluid_ros.graph import EXECUTABLES as ENTRY
from fluid_ros.run import schema

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    colcon = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')
    ws = tmp_path_factory.mktemp('ws')
    r = subprocess.run([colcon, 'build', '--base-paths', str(ROOT), '--build-base',
                        str(ws / 'build'), '--install-base', str(ws / 'install'),
                        '--event-handlers', 'console_direct-'], cwd=ws, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return ws / 'install'


def ros_run_env(install: Path, domain: int) -> dict[str, str]:
    """What sourcing install/setup.bash gives a node (prefix + python path)."""
    env = env_for(domain)
    prefix = install / 'fluid_ros'
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(prefix)] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    env['PYTHONPATH'] = str(site)
    return env


def test_ros2_run_finds_and_runs_the_controller(colcon_install, tmp_path):
    d = fresh_domain()
    env = ros_run_env(colcon_install, d)
    # ros2 run's lookup: ament index → <prefix>/lib/<package>/<executable>
    code = ('from ament_index_python.packages import get_package_prefix, '
            'get_package_share_directory; import fluid_ros; '
            "print(get_package_prefix('fluid_ros')); "
            "print(get_package_share_directory('fluid_ros')); print(fluid_ros.__file__)")
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         cwd=tmp_path, check=True).stdout.split()
    prefix, share, module = map(Path, out)
    assert prefix == colcon_install / 'fluid_ros'
    assert str(module).startswith(str(colcon_install))          # the installed copy
    for exe in ENTRY:
        assert os.access(prefix / 'lib' / 'fluid_ros' / exe, os.X_OK), exe
    assert (share / 'config' / 'paper.yaml').is_file()
    assert (share / 'launch' / 'testbed.launch.py').is_file()
    exe = prefix / 'lib' / 'fluid_ros' / 'controller'
    proc = subprocess.Popen([str(exe), '--ros-args', '-r', '__ns:=/t',
                             '--params-file', str(share / 'config' / 'paper.yaml')],
                            env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        with ros_context(d) as (node, ex):
            assert spin_until(ex, lambda: node.count_publishers('/t/infusion_rate/command') > 0,
                              60)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out


def test_launch_file_compiles_and_names_real_things():
    f = ROOT / 'launch' / 'testbed.launch.py'
    py_compile.compile(str(f), doraise=True)
    tree = ast.parse(f.read_text())
    params, graph_names = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            params |= {k.value for k in node.keys if isinstance(k, ast.Constant)}
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                node.value.id == 'graph':
            graph_names.add(node.attr)
    # node names, executables and topics come from the one table, not from literals
    assert {'loop_processes', 'CONTROLLER_NODE', 'PATIENT', 'PUMP', 'RECORDER'} <= graph_names
    assert not any(isinstance(n, ast.keyword) and n.arg == 'executable' and
                   isinstance(n.value, ast.Constant) for n in ast.walk(tree))
    known = set(schema.SPEC_BY_NAME) | {'use_sim_time', 'recorder.output_dir',
                                           'recorder.params_file', 'live.loops', 'live.port'}
    assert params and params <= known, params - known
    assert {'recorder.params_file', 'pump.command_source'} <= params
    assert (ROOT / 'config' / 'paper.yaml').is_file()


def _ros_imports() -> set[str]:
    """Top-level ROS packages imported anywhere in the package or the launch file."""
    ros = set()
    for f in [*(ROOT / 'fluid_ros').rglob('*.py'), *(ROOT / 'launch').glob('*.py')]:
        for node in ast.walk(ast.parse(f.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module
                and node.level == 0 else [])
            for n in names:
                top = n.split('.')[0]
                if top in ('rclpy', 'launch', 'launch_ros', 'ament_index_python') or \
                        top.endswith(('_msgs', '_interfaces')):
                    ros.add(top)
    return ros


def test_package_xml_declares_what_the_nodes_import():
    import xml.etree.ElementTree as ET
    text = (ROOT / 'package.xml').read_text()
    declared = {e.text for e in ET.fromstring(text) if e.tag in ('exec_depend', 'depend')}
    imported = _ros_imports()
    assert {'rclpy', 'std_msgs', 'lifecycle_msgs', 'launch_ros'} <= imported   # the scan works
    assert imported <= declared, imported - declared
    assert '<build_type>ament_python</build_type>' in text
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/fluid_ros' in cfg and 'install_scripts=$base/lib/fluid_ros' in cfg
