"""``ros2 launch`` and ``fluid-ros launch`` start the same graph.

launch/testbed.launch.py is evaluated here with stand-ins for the ``launch`` and
``launch_ros`` classes it uses (not installable here: each records what it was given), and
its Node actions are compared with the command lines ``fluid-ros launch`` spawns, parsed
the way ROS 2 parses ``--ros-args`` (``-p name:=value`` is YAML). Finding: the launch file
gave ``graph.expect_recorder`` to the patient only, the launcher to pump, controller and
patient.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from fluid_ros import graph
from fluid_ros.graph import launcher, processes

ROOT = Path(__file__).resolve().parents[1]
SHARE = '/opt/share/fluid_ros'


class _Recorded:
    """A stand-in for any launch class: keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _Substitution(_Recorded):
    def perform(self, context: dict[str, Any]) -> str:
        raise NotImplementedError


def _perform(part: Any, context: dict[str, Any]) -> str:
    if isinstance(part, str):
        return part
    if isinstance(part, list):
        return ''.join(_perform(p, context) for p in part)
    return part.perform(context)


class LaunchConfiguration(_Substitution):
    def perform(self, context: dict[str, Any]) -> str:
        return context[self.args[0]]


class PathJoinSubstitution(_Substitution):
    def perform(self, context: dict[str, Any]) -> str:
        return '/'.join(_perform(p, context) for p in self.args[0])


class FindPackageShare(_Substitution):
    def perform(self, context: dict[str, Any]) -> str:
        assert self.args[0] == 'fluid_ros'
        return SHARE


def _stub_modules() -> dict[str, types.ModuleType]:
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction',
                                'RegisterEventHandler', 'SetEnvironmentVariable'],
             'launch.event_handlers': ['OnProcessExit'], 'launch.events': ['Shutdown'],
             'launch.substitutions': ['EnvironmentVariable'],
             'launch_ros.actions': ['Node'], 'launch_ros': [],
             'launch_ros.substitutions': []}
    mods = {}
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for c in classes:
            setattr(m, c, type(c, (_Recorded,), {}))
        mods[mod] = m
    mods['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    mods['launch.substitutions'].PathJoinSubstitution = PathJoinSubstitution
    mods['launch_ros.substitutions'].FindPackageShare = FindPackageShare
    return mods


def launch_file_nodes(monkeypatch, path: Path, **arguments: str) -> list[dict[str, Any]]:
    """The Node actions of the launch file, with every declared argument's default."""
    mods = _stub_modules()
    for name, m in mods.items():
        monkeypatch.setitem(sys.modules, name, m)
    spec = importlib.util.spec_from_file_location('testbed_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    actions = module.generate_launch_description().args[0]
    context = {a.args[0]: a.kwargs['default_value'] for a in actions
               if type(a).__name__ == 'DeclareLaunchArgument'}
    context.update(arguments)
    opaque = [a for a in actions if type(a).__name__ == 'OpaqueFunction']
    nodes = []
    for op in opaque:
        for a in op.kwargs['function'](context):
            if type(a).__name__ == 'Node':
                k = a.kwargs
                files = [_perform(p, context) for p in k['parameters']
                         if not isinstance(p, dict)]
                overrides = {n: v for p in k['parameters'] if isinstance(p, dict)
                             for n, v in p.items()}
                nodes.append({'executable': k['executable'],
                              'namespace': k.get('namespace') or '',
                              'remappings': sorted(map(tuple, k.get('remappings') or [])),
                              'params_files': files, 'parameters': overrides})
    return nodes


def parse_ros_args(cmd: list[str]) -> dict[str, Any]:
    """A node's command line as ROS 2 reads it: -r from:=to, -p name:=YAML, --params-file."""
    assert cmd[1:3] == ['-m', 'fluid_ros.nodes'] and cmd[4] == '--ros-args', cmd
    out: dict[str, Any] = {'executable': cmd[3], 'namespace': '', 'remappings': [],
                           'params_files': [], 'parameters': {}}
    it = iter(cmd[5:])
    for flag in it:
        value = next(it)
        if flag == '-r':
            src, dst = value.split(':=')
            if src == '__ns':
                out['namespace'] = dst
            else:
                out['remappings'].append((src, dst))
        elif flag == '-p':
            name, text = value.split(':=', 1)
            out['parameters'][name] = yaml.safe_load(text)
        elif flag == '--params-file':
            out['params_files'].append(value)
        else:
            raise AssertionError(f'unexpected argument {flag!r} in {cmd}')
    out['remappings'].sort()
    return out


def launcher_nodes(tmp_path: Path, params_file: str, controllers: tuple[str, ...],
                   live: tuple[str, int] | None) -> list[dict[str, Any]]:
    """What fluid-ros launch spawns (its spawner replaced by one that keeps the lines)."""
    cmds: list[list[str]] = []
    g = processes.Graph(tmp_path)
    launcher._start_nodes(g, lambda name, cmd, log, env, external: cmds.append(cmd),
                          {'': Path(params_file)}, controllers, tmp_path, {}, True, live)
    return [parse_ros_args(c) for c in cmds]


@pytest.mark.parametrize('live', [False, True])
def test_ros2_launch_and_fluid_ros_launch_start_the_same_nodes(monkeypatch, tmp_path, live):
    params = f'{SHARE}/config/paper.yaml'
    out = str(tmp_path)
    from_file = launch_file_nodes(monkeypatch, ROOT / 'launch' / 'testbed.launch.py',
                                  out=out, live=str(live).lower())
    from_cli = launcher_nodes(tmp_path, params, tuple(graph.CONTROLLER_NODE),
                              ('127.0.0.1', 8765) if live else None)
    assert len(from_file) == len(from_cli) == 4 * len(graph.CONTROLLER_NODE) + live
    for a, b in zip(from_file, from_cli):
        assert a == b, (a['executable'], a['namespace'])
    # and what they agree on is the graph every loop needs
    for n in from_cli:
        if n['executable'] == graph.LIVE:
            continue
        if n['executable'] != graph.RECORDER:
            assert n['parameters']['graph.expect_recorder'] is True, n
        assert ('/clock', f"{n['namespace']}/clock") in n['remappings']
        assert n['parameters'].get('use_sim_time', False) == (n['executable'] != graph.PATIENT)
