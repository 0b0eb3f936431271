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

from fluid_ros import scenarios
from fluid_ros.nodes.executables import ENTRY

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
    exes, params = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'executable' and \
                isinstance(node.value, ast.Constant):
            exes.add(node.value.value)
        if isinstance(node, ast.Tuple) and len(node.elts) == 2 and all(
                isinstance(e, ast.Constant) for e in node.elts) and \
                node.elts[0].value in ('rhc', 'pid'):
            exes.add(node.elts[1].value)           # the LOOPS table: (namespace, executable)
        if isinstance(node, ast.Dict):
            params |= {k.value for k in node.keys if isinstance(k, ast.Constant)}
    assert exes and exes <= set(ENTRY), exes - set(ENTRY)
    assert {'patient', 'pump', 'recorder', 'controller', 'pid_controller'} <= exes
    known = set(scenarios.SPEC_BY_NAME) | {'use_sim_time', 'recorder.output_dir'}
    assert params and params <= known, params - known
    assert (ROOT / 'config' / 'paper.yaml').is_file()


def test_package_xml_declares_what_the_nodes_import():
    text = (ROOT / 'package.xml').read_text()
    for dep in ('rclpy', 'std_msgs', 'diagnostic_msgs', 'rosgraph_msgs'):
        assert f'<exec_depend>{dep}</exec_depend>' in text
    assert '<build_type>ament_python</build_type>' in text
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/fluid_ros' in cfg and 'install_scripts=$base/lib/fluid_ros' in cfg
