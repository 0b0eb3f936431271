"""Scenario files: ROS-parameter YAML in, ROS-parameter YAML out.

Every number of a run lives in one place: ``config/<scenario>.yaml`` in ROS 2
parameter-file format (``/**: ros__parameters: {...}``), read both by the in-process
simulator (here, without rclpy) and by every node of the graph (``--ros-args
--params-file``), and checked against the one schema (``run.schema``). Files are read
strictly (size limit, no duplicate keys, one line per error) and written by
``render_yaml``. May import ``run.schema`` and ``errors``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from fluid_ros.errors import ParameterError
from fluid_ros.run.schema import SCHEMA, flatten, validate


def config_dir() -> Path:
    """Where the shipped scenario files are.

    A source checkout (``config/`` beside the package), else ``share/fluid_ros/config``
    under the install prefix — where both colcon and pip put setup.py's data_files.

    Returns
    -------
    Path
        The first of the checkout's ``config/``, ``share/fluid_ros/config`` under
        ``sys.prefix`` and under each ``AMENT_PREFIX_PATH`` prefix that holds ``paper.yaml``;
        the checkout's ``config/`` if none does.
    """
    checkout = Path(__file__).resolve().parents[2]        # fluid_ros/run/ → the checkout
    candidates = [checkout / 'config', Path(sys.prefix) / 'share' / 'fluid_ros' / 'config']
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / 'fluid_ros' / 'config')
    for c in candidates:
        if (c / 'paper.yaml').is_file():
            return c
    return candidates[0]


MAX_FILE_BYTES = 1 << 20      # a scenario file is a few kB; refuse anything absurd


def read_text_file(path: Path, what: str, max_bytes: int = MAX_FILE_BYTES) -> str:
    """A small, regular, UTF-8 text file, or ParameterError naming it.

    Regular files only (a FIFO would hang the reader, /dev/zero never ends), at most
    ``max_bytes``, strictly UTF-8.

    Parameters
    ----------
    path : Path
        The file.
    what : str
        What the file is, for the error messages (e.g. ``'scenario file'``).
    max_bytes : int, optional
        The size limit [bytes]; default ``MAX_FILE_BYTES`` (1 MiB).

    Returns
    -------
    str
        The file's text.

    Raises
    ------
    ParameterError
        If the file is not a regular file, cannot be read, is larger than ``max_bytes`` or
        is not UTF-8.
    """
    import stat
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ParameterError(f'{path}: {what} is not a regular file')
        if st.st_size > max_bytes:
            raise ParameterError(f'{path}: {what} is {st.st_size} bytes (limit {max_bytes})')
        with open(path, 'rb') as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ParameterError(f'{path}: cannot read {what} ({exc.strerror})') from None
    if len(data) > max_bytes:
        raise ParameterError(f'{path}: {what} is larger than {max_bytes} bytes')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ParameterError(f'{path}: {what} is not UTF-8 text (byte {exc.start})') from None


def one_line(exc: Exception) -> str:
    """An exception's message on one line (CLI errors are one line).

    Parameters
    ----------
    exc : Exception
        The exception.

    Returns
    -------
    str
        ``str(exc)`` with every run of whitespace (newlines included) made one space.
    """
    return ' '.join(str(exc).split())


# libyaml's safe loader where PyYAML has it (the same documents, 5-8× faster: 16 ms per
# parameter file and 55 ms per bag metadata.yaml before), else PyYAML's own
SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class _NoDuplicateKeysLoader(SAFE_LOADER):
    """Safe loader that refuses duplicate keys; aliases pass it.

    Not strict on its own: files are read only through :func:`strict_load`, which refuses
    aliases first.
    """

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}', key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def strict_load(text: str) -> Any:
    """YAML without aliases (no alias bombs) and without duplicate keys; yaml.YAMLError else.

    The event stream is checked for aliases before anything is composed, so an alias is
    refused before it could be expanded.

    Parameters
    ----------
    text : str
        The YAML document.

    Returns
    -------
    Any
        The document as PyYAML's safe loader builds it.

    Raises
    ------
    ConstructorError
        (``yaml.constructor.ConstructorError``) If the document has an alias or a mapping
        with a duplicate key.
    YAMLError
        Any other error of the YAML (``yaml.YAMLError``).
    """
    for event in yaml.parse(text, Loader=SAFE_LOADER):
        if isinstance(event, yaml.AliasEvent):
            raise yaml.constructor.ConstructorError(
                None, None, 'YAML aliases are not allowed in parameter files',
                event.start_mark)
    return yaml.load(text, Loader=_NoDuplicateKeysLoader)  # noqa: S506 - a safe loader


def load_file(path: str | Path) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file and return validated, flattened parameters.

    Accepts one or more node sections (``/**``, ``patient``, ...); all must agree
    on every name they share, so that one file drives every node consistently.

    Parameters
    ----------
    path : str or Path
        The parameter file.

    Returns
    -------
    dict
        Every parameter by dotted name (``schema.validate``: defaults for those the file
        does not set).

    Raises
    ------
    ParameterError
        Naming the file: if it cannot be read (:func:`read_text_file`), is not valid YAML, is
        not a mapping of node sections each with a ``ros__parameters`` mapping, two
        sections set a name differently, or the parameters do not validate.
    """
    path = Path(path)
    text = read_text_file(path, 'scenario file')
    try:
        doc = strict_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f'{path}: not valid YAML ({one_line(exc)})') from None
    if not isinstance(doc, dict) or not doc:
        raise ParameterError(f'{path}: expected "<node>: ros__parameters: {{...}}"')
    values: dict[str, Any] = {}
    for node, section in doc.items():
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ParameterError(f'{path}: section {node!r} has no ros__parameters mapping')
        for name, value in flatten(section['ros__parameters']).items():
            if name in values and values[name] != value:
                raise ParameterError(f'{path}: {name} differs between node sections')
            values[name] = value
    try:
        return validate(values)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in config/.

    Returns
    -------
    list of str
        The stems of the ``*.yaml`` files in :func:`config_dir`, sorted.
    """
    return sorted(p.stem for p in config_dir().glob('*.yaml'))


def load(name_or_path: str) -> dict[str, Any]:
    """Load a shipped scenario by name, or any parameter file by path.

    Parameters
    ----------
    name_or_path : str
        A path (taken as one if it ends in ``.yaml`` or ``.yml`` or exists), else the name of
        a scenario in :func:`config_dir`.

    Returns
    -------
    dict
        The validated parameters (:func:`load_file`).

    Raises
    ------
    ParameterError
        If no shipped scenario has that name, or as :func:`load_file`.
    """
    p = Path(name_or_path)
    if p.suffix in ('.yaml', '.yml') or p.exists():
        return load_file(p)
    candidate = config_dir() / f'{name_or_path}.yaml'
    if not candidate.exists():
        raise ParameterError(
            f'unknown scenario {name_or_path!r}; shipped: {", ".join(scenario_names())}')
    return load_file(candidate)


def with_overrides(params: Mapping[str, Any],
                   overrides: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """Re-validate ``params`` with some values replaced.

    Parameters
    ----------
    params : Mapping[str, Any]
        Parameters by dotted name.
    overrides : Iterable[tuple[str, Any]]
        (dotted name, value) pairs that replace or add values.

    Returns
    -------
    dict
        The merged parameters, validated (``schema.validate``).

    Raises
    ------
    ParameterError
        From ``schema.validate``, if the merged set is not valid.
    """
    vals = dict(params)
    vals.update(dict(overrides))
    return validate(vals)


def render_yaml(values: Mapping[str, Any], names: Iterable[str] | None = None,
                header: str = '') -> str:
    """ROS 2 parameter YAML (``/**: ros__parameters:``) with unit/provenance comments.

    Parameters
    ----------
    values : Mapping[str, Any]
        Parameters by dotted name; it must hold every name written (those of ``SCHEMA``, or of
        ``names``).
    names : Iterable[str] or None, optional
        Write only these parameters; None (the default): all of ``SCHEMA``.
    header : str, optional
        Text written first, each line as a ``#`` comment; default none.

    Returns
    -------
    str
        The YAML text, grouped by the first part of each name. An empty list is written as
        a comment only (rcl's YAML parser cannot type an empty sequence, so it stays at its
        default); a float whose literal has no decimal point or exponent gets ``.0`` (ROS 2
        parameter types come from the YAML literal).
    """
    wanted = None if names is None else set(names)
    groups: dict[str, list[str]] = {}
    notes: dict[str, list[str]] = {}
    for spec in SCHEMA:
        if wanted is not None and spec.name not in wanted:
            continue
        g, _, leaf = spec.name.partition('.')
        v = values[spec.name]
        if isinstance(v, list) and not v:
            # rcl's YAML parser cannot type an empty sequence: leave it at its default.
            notes.setdefault(g, []).append(f'    # {spec.name}: []  [{spec.unit}] '
                                           f'{spec.description} (default: empty)')
            continue
        text = yaml.safe_dump(v, default_flow_style=True).strip()
        if text.endswith('...'):
            text = text[:-3].strip()
        if isinstance(v, float) and '.' not in text and 'e' not in text:
            text += '.0'            # ROS 2 parameter types come from the YAML literal
        comment = f'[{spec.unit}] {spec.description}; {spec.provenance}'
        groups.setdefault(g, []).append(f'      {leaf}: {text}  # {comment}')
    lines = [f'# {ln}' if ln else '#' for ln in header.splitlines()]
    lines += ['/**:', '  ros__parameters:']
    for g in dict.fromkeys([*groups, *notes]):
        lines += notes.get(g, [])
        if g in groups:
            lines += [f'    {g}:', *groups[g]]
    return '\n'.join(lines) + '\n'


