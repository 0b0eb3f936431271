"""The package as a ROS 2 user gets it: colcon build, ros2-run lookup, launch file."""

from __future__ import annotations

import ast
import json
import os
import py_compile
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import env_for, fresh_domain, ros_context, spin_until

from fluid_ros.graph import EXECUTABLES as ENTRY

ROOT = Path(__file__).resolve().parents[1]
INTERFACES = 'fluid_ros_interfaces'


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    colcon = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')
    ws = tmp_path_factory.mktemp('ws')
    # the interface package is a second base path: colcon does not look inside a package
    env = dict(os.environ)
    for var in ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH'):    # ament_cmake: the venv's wheels
        env[var] = os.pathsep.join([p for p in env.get(var, '').split(os.pathsep) if p]
                                   + [sys.prefix])
    r = subprocess.run([colcon, 'build', '--base-paths', str(ROOT), str(ROOT / INTERFACES),
                        '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install'),
                        '--event-handlers', 'console_direct-'], cwd=ws, capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    share = ws / 'install' / INTERFACES / 'share' / INTERFACES
    assert (share / 'msg' / 'PatientStep.msg').is_file()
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


def test_launch_file_compiles_and_takes_its_nodes_from_the_graph_table():
    f = ROOT / 'launch' / 'testbed.launch.py'
    py_compile.compile(str(f), doraise=True)
    tree = ast.parse(f.read_text())
    graph_names = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                   and isinstance(n.value, ast.Name) and n.value.id == 'graph'}
    # node names, executables and parameters come from the one table, not from literals
    # (what it then starts: test_launch_paths.py)
    assert {'loop_launch', 'live_launch', 'CONTROLLER_NODE', 'PATIENT'} <= graph_names
    assert not any(isinstance(n, ast.keyword) and n.arg in ('executable', 'parameters') and
                   isinstance(n.value, (ast.Constant, ast.Dict)) for n in ast.walk(tree))
    assert not any(isinstance(n, ast.Dict) for n in ast.walk(tree))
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


# ----- setup.py against the files the package opens, the node processes and package.xml
def _setup_call() -> dict[str, ast.expr]:
    """The keywords of setup.py's setup(...) call, from its AST (setup.py is not run)."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and isinstance(n.func, ast.Name) and n.func.id == 'setup')
    return {k.arg: k.value for k in call.keywords if k.arg}


def test_files_opened_beside_the_modules_ship_unzipped():
    """Modules open files by Path(__file__), which a zipped egg has not: zip_safe=False."""
    users = sorted(str(f.relative_to(ROOT)) for f in (ROOT / 'fluid_ros').rglob('*.py')
                   if any(isinstance(n, ast.Name) and n.id == '__file__'
                          for n in ast.walk(ast.parse(f.read_text()))))
    assert 'fluid_ros/graph/__init__.py' in users, users         # the premise holds
    from fluid_ros import graph
    assert graph.FASTDDS_PROFILE.is_file()                      # a real file beside it ...
    kw = _setup_call()
    data = {c.value for c in ast.walk(kw['package_data']) if isinstance(c, ast.Constant)}
    assert graph.FASTDDS_PROFILE.name in data                   # ... shipped as package data
    assert isinstance(kw.get('zip_safe'), ast.Constant) and kw['zip_safe'].value is False


def _requirement_name(req: str) -> str:
    return re.split(r'[<>=!~;\[ ]', req, maxsplit=1)[0].lower()


def setup_requirements() -> dict[str, str]:
    """setup.py's runtime requirements → '' (install_requires) or the extra that has them."""
    kw = _setup_call()
    out = {_requirement_name(r): '' for r in ast.literal_eval(kw['install_requires'])}
    extras = kw['extras_require']
    assert isinstance(extras, ast.Dict)
    for k, v in zip(extras.keys, extras.values):
        if isinstance(k, ast.Constant) and k.value in ('trial', 'live'):
            out.update({_requirement_name(r): k.value for r in ast.literal_eval(v)})
    return out


# pip name → rosdep key, for the keys that exist in ros/rosdistro rosdep/python.yaml (commit
# 8468e88, 2026-08-22; base.yaml has none of these). Looked up there, not guessed: daqp,
# mcap, zstandard, threadpoolctl, dask, distributed and foxglove-sdk have no key.
ROSDEP_KEY = {'setuptools': 'python3-setuptools', 'numpy': 'python3-numpy',
              'scipy': 'python3-scipy', 'casadi': 'casadi-pip', 'pyyaml': 'python3-yaml',
              'matplotlib': 'python3-matplotlib', 'mcap-ros2-support': 'mcap-ros2-support',
              'pyserial': 'python3-serial', 'rosbags': 'python3-rosbags-pip',
              'tqdm': 'python3-tqdm'}


def package_xml_pip_only() -> dict[str, str]:
    """package.xml's pip-only list (in its comments) → '' or the extra it names."""
    import xml.etree.ElementTree as ET
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.fromstring((ROOT / 'package.xml').read_text(), parser=parser)
    out: dict[str, str] = {}
    for c in root.iter(ET.Comment):
        for m in re.finditer(r'^\s*pip-only(?:, extra (\w+))?:(.*)$', c.text, re.M):
            out.update(dict.fromkeys(m.group(2).split(), m.group(1) or ''))
    return out


def test_every_runtime_requirement_is_a_rosdep_key_or_listed_pip_only():
    import xml.etree.ElementTree as ET
    declared = {e.text for e in ET.fromstring((ROOT / 'package.xml').read_text())
                if e.tag in ('exec_depend', 'depend')}
    reqs, pip_only = setup_requirements(), package_xml_pip_only()
    assert {'numpy', 'daqp', 'dask', 'foxglove-sdk'} <= set(reqs)      # the parse works
    assert pip_only, 'package.xml has no pip-only list'
    for name, extra in reqs.items():
        key = ROSDEP_KEY.get(name)
        if key is not None:
            assert key in declared, f'{name}: declare its rosdep key {key} in package.xml'
            assert name not in pip_only, f'{name} has a rosdep key ({key}): not pip-only'
        else:
            assert pip_only.get(name) == extra, (
                f'{name}: no rosdep key; list it in package.xml as pip-only'
                + (f', extra {extra}' if extra else ''))
    assert set(pip_only) <= set(reqs), set(pip_only) - set(reqs)      # no stale entries
    assert 'pip-only' in (ROOT / 'README.md').read_text()              # users are pointed there


HEAVY = ('dask', 'distributed', 'foxglove')     # the extras 'trial' and 'live'
PROBE = ('import importlib, json, sys\n'
         'for m in sys.argv[1:]:\n'
         '    importlib.import_module(m)\n'
         'print(json.dumps(sorted({k.split(".")[0] for k in sys.modules} & set(%r))))' % (HEAVY,))


def heavy_after_import(*modules: str) -> list[str]:
    """Which of HEAVY a fresh interpreter holds after importing ``modules``."""
    r = subprocess.run([sys.executable, '-c', PROBE, *modules], capture_output=True,
                       text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_import_probe_sees_dask():
    assert heavy_after_import('distributed') == ['dask', 'distributed']


NODE_MODULES = sorted({target.partition(':')[0] for target in ENTRY.values()})


@pytest.mark.parametrize('module', NODE_MODULES)
def test_no_node_module_imports_dask_or_foxglove(module):
    """Not even the live node (its view imports foxglove when it starts serving).

    The fork server preloads the live node's module with --live: imported there, foxglove
    would be in every node forked from the server.
    """
    assert heavy_after_import(module) == []


def test_the_fork_servers_preload_imports_neither():
    """What ``spawn.start_fork_server`` imports with --live: every node module + preload."""
    from fluid_ros import graph
    assert heavy_after_import(*NODE_MODULES, *graph.PRELOAD_MODULES) == []


MISSING = ('import sys\n'
           'for m in sys.argv[1].split(","):\n'
           '    sys.modules[m] = None         # as if not installed: its import fails\n'
           'from fluid_ros.cli import main\n'
           'sys.exit(main(sys.argv[2:]))')


@pytest.mark.parametrize('missing, argv, extra', [
    ('distributed,dask', ['trial', '--patients', '2', '--scheduler', 'tcp://127.0.0.1:9'],
     'trial'),
    ('foxglove', ['launch', '--live', '--spawn', 'exec', '--controllers', 'rhc'], 'live'),
])
def test_a_missing_extra_is_one_line_naming_it(tmp_path, missing, argv, extra):
    out = tmp_path / 'out'
    r = subprocess.run([sys.executable, '-c', MISSING, missing, *argv, '--out', str(out)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.count('\n') == 1 and f"pip install 'fluid_ros[{extra}]'" in r.stderr, \
        r.stderr
    assert not out.exists()                 # refused before anything was written


def test_the_live_view_without_foxglove_names_the_extra(monkeypatch):
    """The live node's own path (``ros2 run fluid_ros live``): a ParameterError, one line."""
    from fluid_ros.errors import ParameterError
    from fluid_ros.io import live
    monkeypatch.setitem(sys.modules, 'foxglove', None)
    with pytest.raises(ParameterError, match=r"pip install 'fluid_ros\[live\]'"):
        live.LiveView(['rhc'], port=0)
