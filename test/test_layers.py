"""The dependency rule of msg_docs/architecture.md: lower layers never import higher ones.

Every import statement of every module under fluid_ros/ — at the top or inside a function —
is read with ``ast`` (not by importing anything) and its target's layer compared with the
importer's. Nothing outside ``fluid_ros.nodes`` imports rclpy or a ROS message package.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / 'fluid_ros'
# lowest first (msg_docs/architecture.md); a module may import its own layer and lower ones
LAYERS = ('errors', 'blas', 'state_machine', 'patient', 'ocp', 'control', 'pump', 'run',
          'graph', 'io', 'nodes', 'cli')
RANK = {'errors': 0, 'blas': 0, 'state_machine': 0,
        **{name: i - 2 for i, name in enumerate(LAYERS) if i >= 3}}
ROS = ('rclpy', 'std_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces',
       'lifecycle_msgs', 'builtin_interfaces', 'rmw')


def modules() -> list[Path]:
    return sorted(p for p in PKG.rglob('*.py') if '__pycache__' not in p.parts)


def layer_of(dotted: str) -> str | None:
    """'fluid_ros.ocp.qp' → 'ocp'; the package itself (fluid_ros) has no layer."""
    parts = dotted.split('.')
    return parts[1] if len(parts) > 1 and parts[0] == 'fluid_ros' else None


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted target) of every import in the file, lazy ones included.

    ``from fluid_ros.a import b`` gives ``fluid_ros.a.b``: b may be a module or a name, its
    layer is a's either way.
    """
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split('.')[0] == 'fluid_ros':      # the name may be a module
                out += [(node.lineno, f'{node.module}.{a.name}') for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return out


def dotted(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix('')
    parts = list(rel.parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def test_every_module_has_a_layer():
    for path in modules():
        name = dotted(path)
        if name == 'fluid_ros':
            continue
        assert layer_of(name) in RANK, f'{name}: not in a layer of msg_docs/architecture.md'


@pytest.mark.parametrize('path', modules(), ids=lambda p: dotted(p))
def test_no_module_imports_a_higher_layer_or_ros_outside_nodes(path):
    me = layer_of(dotted(path))
    if me is None:
        return
    bad = []
    for line, target in imports(path):
        top = target.split('.')[0]
        if top in ROS and me != 'nodes':
            bad.append(f'line {line}: {target} (ROS outside fluid_ros.nodes)')
        there = layer_of(target)
        if there is not None and RANK[there] > RANK[me]:
            bad.append(f'line {line}: {target} (layer {there} above {me})')
    assert not bad, f'{dotted(path)}: ' + '; '.join(bad)


def test_the_rule_can_fail(tmp_path):
    """The checker itself: a lower layer importing a higher one is caught."""
    bad = tmp_path / 'm.py'
    bad.write_text('def f():\n    from fluid_ros.io import records\n    import rclpy\n')
    found = imports(bad)
    assert (2, 'fluid_ros.io.records') in found and (3, 'rclpy') in found
    assert RANK[layer_of('fluid_ros.io.records')] > RANK['patient']


def module_graph(paths: list[Path]) -> dict[str, set[str]]:
    """Module → the fluid_ros modules it imports (type-checking imports included).

    ``from fluid_ros.a import b`` is module a.b where that is a module, else a; a package's
    ``__init__`` (its re-exports) is not followed.
    """
    names = {dotted(p) for p in paths if p.name != '__init__.py'}
    graph: dict[str, set[str]] = {}
    for path in paths:
        if path.name == '__init__.py':
            continue
        targets = set()
        for _, target in imports(path):
            mod = target if target in names else target.rpartition('.')[0]
            if mod in names and mod != dotted(path):
                targets.add(mod)
        graph[dotted(path)] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every module that reaches itself through its imports, with the path (depth first)."""
    found, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 'open'
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 'open':
                found.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 'done'

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_module_imports_itself_through_others():
    """No import circle, not even one for annotations only (msg_docs/architecture.md)."""
    assert not cycles(module_graph(modules()))


def test_the_circle_check_can_fail(tmp_path):
    pkg = tmp_path / 'fluid_ros' / 'ocp'
    pkg.mkdir(parents=True)
    (pkg / 'a.py').write_text('from fluid_ros.ocp.b import B\n')
    (pkg / 'b.py').write_text('from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
                              '    from fluid_ros.ocp.a import A\n')
    global PKG
    saved, PKG = PKG, tmp_path / 'fluid_ros'
    try:
        found = cycles(module_graph(sorted(pkg.glob('*.py'))))
    finally:
        PKG = saved
    assert found == [['fluid_ros.ocp.a', 'fluid_ros.ocp.b', 'fluid_ros.ocp.a']]


def test_architecture_doc_names_every_layer_and_package():
    doc = (PKG.parent / 'msg_docs' / 'architecture.md').read_text(encoding='utf-8')
    for layer in LAYERS:
        assert f'`{layer}`' in doc, layer
    for path in modules():
        if path.name != '__init__.py' and path.parent != PKG:
            rel = path.relative_to(PKG).as_posix()
            assert rel in doc, f'msg_docs/architecture.md does not list {rel}'


MODULE_LINES = 300


def code_lines(src: str) -> int:
    """A module's lines without its docstrings (module, class and function ones)."""
    doc = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            first = docstring_node(node)
            if first is not None:
                doc |= set(range(first.lineno, first.end_lineno + 1))
    return src.count('\n') - len(doc)


def docstring_node(node: ast.AST) -> ast.Expr | None:
    """The statement holding ``node``'s docstring (its first, a string literal), or None."""
    first = node.body[0] if node.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
            and isinstance(first.value.value, str):
        return first
    return None


def test_long_modules_say_why():
    """A module over 300 lines of code says why in one line; a shorter one has no stale note.

    Docstrings do not count (the public API's numpydoc sections are long by design).
    """
    bad = []
    for path in modules():
        src = path.read_text(encoding='utf-8')
        n = code_lines(src)
        noted = re.search(r'^# Over 300 lines: \S.{10,}\.$', src, flags=re.M)
        if (n > MODULE_LINES) != bool(noted):
            bad.append(f'{dotted(path)}: {n} lines of code, '
                       + ('a stale note' if noted else 'no note'))
    assert not bad, bad


def test_long_functions_say_why():
    """No function over ~40 lines of code without a reason stated in it (a ``# Long (``).

    Its docstring does not count (numpydoc sections are long by design). The note's "N
    lines" must be true: the function's lines without its docstring and without the
    note's own comment lines (the ``# Long (`` line and the comment lines right after it).
    """
    bad = []
    for path in modules():
        src = path.read_text(encoding='utf-8')
        lines = src.split('\n')
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                body = lines[node.lineno - 1:node.end_lineno]
                first = docstring_node(node)
                if first is not None:
                    body = body[:first.lineno - node.lineno] + body[first.end_lineno
                                                                     - node.lineno + 1:]
                notes = [i for i, line in enumerate(body) if '# Long (' in line]
                if len(body) > 40 and not notes:
                    bad.append(f'{dotted(path)}.{node.name}: {len(body)} lines')
                for i in notes:
                    end = i + 1
                    while end < len(body) and body[end].lstrip().startswith('#'):
                        end += 1
                    stated = re.search(r'# Long \((\d+) lines\)', body[i])
                    actual = len(body) - (end - i)
                    if stated is None or int(stated.group(1)) != actual:
                        bad.append(f'{dotted(path)}.{node.name}: note says '
                                   f'{stated and stated.group(1)!r} lines, it has {actual}')
    assert not bad, bad
