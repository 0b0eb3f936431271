"""The public API's docstrings are numpydoc (Parameters / Returns / Raises), as python-control's.

The public API: every public top-level function and every public class with its own
``__init__`` in the core (all layers but ``nodes`` and ``cli``, whose public face is the
ROS graph and the command line). The checks are the numpydoc format's own rules, read
from the source with ``ast`` (no import): a function with parameters has a ``Parameters``
section naming each one (``name : type``; several may share a line, ``a, b : float``); one
that returns a value has ``Returns`` (or ``Yields``); one that raises an exception of its
own has ``Raises`` naming it.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / 'fluid_ros'
OUTSIDE = ('nodes', 'cli')          # the ROS adapters and the CLI verbs: not library API


def core_modules() -> list[Path]:
    return sorted(p for p in PKG.rglob('*.py')
                  if p.relative_to(PKG).parts[0] not in OUTSIDE)


def sections(doc: str) -> dict[str, list[str]]:
    """A numpydoc docstring's sections: heading → its lines (a heading is underlined)."""
    lines = doc.split('\n')
    out: dict[str, list[str]] = {}
    current = None
    for i, line in enumerate(lines):
        nxt = lines[i + 1].strip() if i + 1 < len(lines) else ''
        if line.strip() and nxt and set(nxt) == {'-'} and len(nxt) >= len(line.strip()):
            current = line.strip()
            out[current] = []
        elif current is not None and not (set(line.strip()) == {'-'}):
            out[current].append(line)
    return out


def documented_names(lines: list[str]) -> set[str]:
    """The names a Parameters / Raises section gives (its unindented ``name : type`` lines)."""
    indent = min((len(x) - len(x.lstrip()) for x in lines if x.strip()), default=0)
    names: set[str] = set()
    for line in lines:
        if line.strip() and len(line) - len(line.lstrip()) == indent:
            head = line.strip().split(' : ')[0]
            names |= {n.strip().lstrip('*') for n in head.split(',')}
    return names


def params(fn: ast.FunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return [n for n in names if n not in ('self', 'cls')]


def own_raises(fn: ast.FunctionDef) -> set[str]:
    """Exceptions the function raises itself (not in nested functions; not re-raises)."""
    found: set[str] = set()

    def walk(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef,
                                  ast.Lambda)):
                continue
            if isinstance(child, ast.Raise) and child.exc is not None:
                exc = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                if isinstance(exc, ast.Name) and exc.id[0].isupper():
                    found.add(exc.id)
                elif isinstance(exc, ast.Attribute):
                    found.add(exc.attr)
            walk(child)
    walk(fn)
    return found


def returns_value(fn: ast.FunctionDef) -> bool:
    r = fn.returns
    return r is not None and not (isinstance(r, ast.Constant) and r.value is None) \
        and not (isinstance(r, ast.Name) and r.id in ('None', 'NoReturn'))


def problems(fn: ast.FunctionDef, doc: str, label: str) -> list[str]:
    sec = sections(doc)
    bad = []
    want = params(fn)
    if want:
        if 'Parameters' not in sec:
            bad.append(f'{label}: no Parameters section')
        else:
            missing = [n for n in want if n not in documented_names(sec['Parameters'])]
            if missing:
                bad.append(f'{label}: Parameters does not name {missing}')
    if label.endswith('()') and returns_value(fn) and not ({'Returns', 'Yields'} & set(sec)):
        bad.append(f'{label}: no Returns section')
    raised = own_raises(fn)
    if raised:
        if 'Raises' not in sec:
            bad.append(f'{label}: no Raises section (raises {sorted(raised)})')
        else:
            missing = sorted(raised - documented_names(sec['Raises']))
            if missing:
                bad.append(f'{label}: Raises does not name {missing}')
    return bad


def api(path: Path) -> list[tuple[str, ast.FunctionDef, str]]:
    """(label, the function or __init__, the docstring that documents it)."""
    out = []
    for node in ast.parse(path.read_text(encoding='utf-8')).body:
        if node.name.startswith('_') if hasattr(node, 'name') else True:
            continue
        if isinstance(node, ast.FunctionDef):
            out.append((f'{node.name}()', node, ast.get_docstring(node) or ''))
        elif isinstance(node, ast.ClassDef):
            init = next((b for b in node.body if isinstance(b, ast.FunctionDef)
                         and b.name == '__init__'), None)
            if init is not None:
                # numpydoc: the constructor's parameters in the class docstring
                out.append((node.name, init, ast.get_docstring(node) or ''))
    return out


@pytest.mark.parametrize('path', core_modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_the_public_api_is_documented_in_numpydoc(path):
    bad = [b for label, fn, doc in api(path) for b in problems(fn, doc, label)]
    assert not bad, '\n'.join(bad)


def test_the_checker_catches_what_it_should():
    src = '''
def f(a, b, *args, **kw) -> int:
    """Summary.

    Parameters
    ----------
    a, b : float
        Two.
    *args
        More.
    """
    if a:
        raise ValueError('no')
    return 1
'''
    fn = ast.parse(src).body[0]
    bad = problems(fn, ast.get_docstring(fn), 'f()')
    assert any(re.search(r"does not name \['kw'\]", b) for b in bad), bad
    assert any('no Returns' in b for b in bad) and any('no Raises' in b for b in bad), bad
