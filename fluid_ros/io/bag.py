"""rosbag2-compatible MCAP bags, without rclpy: write raw CDR, read back, metadata.yaml.

Layout of a bag directory ``NAME/`` (as ``ros2 bag record -s mcap`` makes it):
``NAME/NAME_0.mcap`` and ``NAME/metadata.yaml``. The MCAP uses profile ``ros2``,
schemas ``ros2msg`` with the complete definition text (dependencies appended after
80 '=' and ``MSG: pkg/msg/Type``, rosbag2's message_definition_encoding), message
encoding ``cdr``, channel metadata ``offered_qos_profiles`` and ``topic_type_hash``,
and a ``rosbag2`` metadata record holding the serialized bag metadata.

Crash safety: the writer closes a chunk when it exceeds ``chunk_bytes`` *or* when
``flush_period_s`` has passed since the last one, and flushes it to disk; a SIGKILL
loses at most the chunk in progress. ``recover`` rewrites what is readable of an
unfinished file into a complete bag (``fluid-ros bag-recover``).
"""
# Over 300 lines: writer, reader, recovery and typestore agree on one MCAP layout.

from __future__ import annotations

import functools
import os
import re
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import yaml

from fluid_ros import graph
from fluid_ros.run.scenarios import SAFE_LOADER

ROSBAG2_VERSION = 9          # metadata.yaml version written by rosbag2 in Jazzy/Kilted
SEPARATOR = '=' * 80
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}


class BagError(RuntimeError):
    """A bag cannot be written or read (with a reason a person can act on)."""


# the checkout's .msg files: what a source tree without a built interface package reads
CHECKOUT_MSG_DIR = Path(__file__).resolve().parents[2] / graph.INTERFACES / 'msg'


def _share_dirs() -> list[Path]:
    dirs = [Path(p) / 'share' for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
            if p]
    dirs.append(Path(sys.prefix) / 'share')
    return dirs


def _msg_text(full_type: str) -> str:
    pkg, _, name = full_type.partition('/msg/')
    candidates = [d / pkg / 'msg' / f'{name}.msg' for d in _share_dirs()]
    if pkg == graph.INTERFACES:
        candidates.append(CHECKOUT_MSG_DIR / f'{name}.msg')
    for f in candidates:
        if f.is_file():
            return f.read_text(encoding='utf-8')
    raise BagError(f'message definition {full_type} not found under {_share_dirs()}')


@functools.lru_cache(maxsize=None)
def typestore() -> Any:
    """The ROS 2 Kilted typestore of rosbags, with our messages registered from their .msg text.

    Each of ``graph.INTERFACE_TYPES`` is registered from the installed package's ``.msg``
    file, or the checkout's when no package is installed. Built once and cached.

    Returns
    -------
    rosbags.typesys.store.Typestore
        The Kilted typestore with our interface types added.

    Raises
    ------
    BagError
        When the ``.msg`` text of one of our types is found neither under the share
        directories nor in the checkout.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    for t in graph.INTERFACE_TYPES:        # their text: the installed package's, or the checkout's
        store.register(get_types_from_msg(_msg_text(t), t))
    return store


def _deps(text: str, pkg: str) -> list[str]:
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line or '=' in line.split()[0]:
            continue
        typ = re.sub(r'\[.*?\]', '', line.split()[0])
        typ = re.sub(r'<=\d+$', '', typ)
        if typ in PRIMITIVES or typ.startswith('string<') or typ.startswith('wstring<'):
            continue
        if '/' not in typ:
            typ = f'{pkg}/{typ}'
        if '/msg/' not in typ:
            a, b = typ.split('/')
            typ = f'{a}/msg/{b}'
        out.append(typ)
    return out


def message_definition(full_type: str) -> str:
    """Complete ``ros2msg`` definition of ``pkg/msg/Type`` with all dependencies.

    Parameters
    ----------
    full_type : str
        The message type, ``pkg/msg/Type``.

    Returns
    -------
    str
        The type's ``.msg`` text, then each dependency's after a line of 80 '=' and
        ``MSG: pkg/msg/Dep`` (rosbag2's message_definition_encoding ``ros2msg``).

    Raises
    ------
    BagError
        When the ``.msg`` file of the type or of one of its dependencies is not found.
    """
    top = _msg_text(full_type)
    seen: dict[str, str] = {}
    stack = _deps(top, full_type.split('/')[0])
    while stack:
        t = stack.pop(0)
        if t in seen:
            continue
        seen[t] = _msg_text(t)
        stack.extend(_deps(seen[t], t.split('/')[0]))
    parts = [top.rstrip('\n')]
    for t, text in seen.items():
        parts.append(f'{SEPARATOR}\nMSG: {t}\n{text.rstrip(chr(10))}')
    return '\n'.join(parts) + '\n'


class _Dumper(getattr(yaml, 'CSafeDumper', yaml.SafeDumper)):   # libyaml: 6x the speed
    """YAML as rosbag2 writes it: no anchors or aliases for repeated values."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_yaml(doc: Any) -> str:
    """Block YAML, keys in insertion order, no anchors/aliases (rosbag2 never writes them).

    Parameters
    ----------
    doc : Any
        The document to dump (plain dicts, lists and scalars).

    Returns
    -------
    str
        The YAML text.
    """
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False)


@functools.lru_cache(maxsize=None)
def rihs01_hash(msg_type: str) -> str:
    """RIHS01 type description hash of a ROS 2 Kilted message type (rosbags computes it).

    Parameters
    ----------
    msg_type : str
        The message type, ``pkg/msg/Type``.

    Returns
    -------
    str
        The ``RIHS01_...`` hash; '' for a type rosbags does not know (rosbag2 then leaves
        the field empty too).
    """
    try:
        return typestore().hash_rihs01(msg_type)
    except KeyError:
        return ''


def qos_yaml(reliability: str = 'reliable', durability: str = 'volatile', depth: int = 10,
             history: str = 'keep_last') -> str:
    """``offered_qos_profiles`` as rosbag2 stores it in MCAP channel metadata (YAML text).

    Deadline, lifespan and liveliness lease duration are infinite; liveliness is
    ``automatic``.

    Parameters
    ----------
    reliability : str, default 'reliable'
        QoS reliability policy.
    durability : str, default 'volatile'
        QoS durability policy.
    depth : int, default 10
        History depth [messages].
    history : str, default 'keep_last'
        QoS history policy.

    Returns
    -------
    str
        YAML list holding the one profile.
    """
    never = {'sec': 9223372036, 'nsec': 854775807}
    prof = {'history': history, 'depth': depth, 'reliability': reliability,
            'durability': durability, 'deadline': never, 'lifespan': never,
            'liveliness': 'automatic', 'liveliness_lease_duration': never,
            'avoid_ros_namespace_conventions': False}
    return dump_yaml([prof])


QOS_DATA = qos_yaml(depth=1000)                              # msg_docs/topics.md: data
QOS_DIAG = qos_yaml(durability='transient_local', depth=100)  # /diagnostics


@dataclass
class Topic:
    """One recorded topic."""

    name: str
    type: str
    qos: str
    type_hash: str = ''
    channel_id: int = 0
    count: int = 0


@dataclass
class BagWriter:
    """Write a rosbag2 MCAP bag directory from serialized (CDR) messages."""

    path: Path
    chunk_bytes: int = 64 * 1024
    flush_period_s: float = 1.0
    defer_flush: bool = False      # True: the owner calls maybe_flush() (off the hot path)
    topics: dict[str, Topic] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from mcap.writer import CompressionType, Writer
        self.path = Path(self.path)
        if self.path.exists() and any(self.path.iterdir()):
            raise BagError(f'{self.path}: exists and is not empty (a bag is never overwritten)')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self.file_name = f'{self.path.name}_0.mcap'
            self._fh = open(self.path / self.file_name, 'wb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create bag ({exc.strerror})') from None
        self._mcap = Writer(self._fh, chunk_size=self.chunk_bytes,
                            compression=CompressionType.ZSTD)
        self._mcap.start(profile='ros2', library='fluid_ros')
        self._schemas: dict[str, int] = {}
        self._last_flush = time.monotonic()
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False

    def add_topic(self, name: str, msg_type: str, qos: str | None = None,
                  type_hash: str = '') -> Topic:
        """Declare a topic (once) before writing to it."""
        if name in self.topics:
            return self.topics[name]
        try:
            return self._add_topic(name, msg_type, qos, type_hash)
        except OSError as exc:
            raise BagError(f'{self.path}: write failed ({exc.strerror})') from None

    def _add_topic(self, name: str, msg_type: str, qos: str | None, type_hash: str) -> Topic:
        if msg_type not in self._schemas:
            self._schemas[msg_type] = self._mcap.register_schema(
                msg_type, 'ros2msg', message_definition(msg_type).encode())
        # a recorder that saw no publisher (or an in-process run) still fills in the hash
        t = Topic(name, msg_type, qos or qos_yaml(), type_hash or rihs01_hash(msg_type))
        t.channel_id = self._mcap.register_channel(
            name, 'cdr', self._schemas[msg_type],
            {'offered_qos_profiles': t.qos, 'topic_type_hash': t.type_hash})
        self.topics[name] = t
        return t

    def add_record(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record (e.g. the run's parameters as ``fluid_ros``)."""
        try:
            self._mcap.add_metadata(name, data)
        except OSError as exc:
            raise BagError(f'{self.path}: write failed ({exc.strerror})') from None

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message; flushes a chunk when it is due."""
        t = self.topics[topic]
        try:
            self._mcap.add_message(t.channel_id, log_time_ns, bytes(data),
                                   publish_time_ns if publish_time_ns is not None
                                   else log_time_ns, sequence=t.count)
        except OSError as exc:                  # a full chunk goes to disk here
            raise BagError(f'{self.path}: write failed ({exc.strerror})') from None
        t.count += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)
        if not self.defer_flush:
            self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush if the chunk in progress is older than ``flush_period_s``."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and push it to the disk."""
        try:
            self._mcap.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise BagError(f'{self.path}: write failed ({exc.strerror})') from None
        self._last_flush = time.monotonic()

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 bag metadata (metadata.yaml content)."""
        start = self.start_ns or 0
        dur = (self.end_ns or start) - start
        total = sum(t.count for t in self.topics.values())
        return {'rosbag2_bagfile_information': {
            'version': ROSBAG2_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': dur},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': total,
            'topics_with_message_count': [
                # version 9: the QoS profiles are a YAML list here (a string in the MCAP)
                {'topic_metadata': {'name': t.name, 'type': t.type,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': yaml.safe_load(t.qos) or [],
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count} for t in self.topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{'path': self.file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': dur},
                       'message_count': total}],
            'custom_data': {},
            'ros_distro': os.environ.get('ROS_DISTRO', 'kilted'),
        }}

    def close(self) -> None:
        """Finish the MCAP (summary, index, rosbag2 record) and write metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        meta = self.metadata()
        info = meta['rosbag2_bagfile_information']
        try:
            try:
                self._mcap.add_metadata('rosbag2', {
                    'serialized_metadata': dump_yaml(info),
                    'ROS_DISTRO': info['ros_distro']})
                self._mcap.finish()
            finally:
                self._fh.close()
            tmp = self.path / 'metadata.yaml.tmp'
            tmp.write_text(dump_yaml(meta), encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
        except OSError as exc:
            # the chunks flushed so far are on disk: fluid-ros bag-recover rescues them
            raise BagError(f'{self.path}: cannot finish the bag ({exc.strerror}); recover '
                           f'what was flushed with: fluid-ros bag-recover {self.path} OUT') \
                from None


def mcap_file(bag: str | Path) -> Path:
    """The MCAP file of a bag directory (or the file itself).

    Parameters
    ----------
    bag : str or Path
        A bag directory, or an MCAP file.

    Returns
    -------
    Path
        ``bag`` itself if it is a file; otherwise the first ``*.mcap`` file of the
        directory in sorted order.

    Raises
    ------
    BagError
        When ``bag`` does not exist, is neither a directory nor a file, holds no
        ``.mcap`` file, or its first ``.mcap`` entry is not a regular file.
    """
    p = Path(bag)
    if p.is_file():
        return p
    if not p.exists():
        raise BagError(f'{p}: no such bag')
    if not p.is_dir():
        raise BagError(f'{p}: not a bag directory or an .mcap file')
    files = sorted(p.glob('*.mcap'))
    if not files:
        raise BagError(f'{p}: no .mcap file in this directory')
    if not files[0].is_file():
        raise BagError(f'{files[0]}: not a regular file')
    return files[0]


MCAP_MAGIC = b'\x89MCAP0\r\n'


def _check_magic(path: Path) -> None:
    """BagError unless ``path`` starts with the MCAP magic (spec: 8 bytes)."""
    try:
        with open(path, 'rb') as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise BagError(f'{path}: {exc.strerror}') from None
    if head != MCAP_MAGIC:
        raise BagError(f'{path}: not an MCAP file (no MCAP magic at the start)')


@dataclass
class Message:
    """One decoded message."""

    topic: str
    type: str
    log_time_ns: int
    msg: Any
    data: bytes
    # the writer's send time (DDS source timestamp: Unix ns, the wall clock), as rosbag2
    # records it; a bag written without it repeats log_time_ns
    publish_time_ns: int = 0


def _decode_errors() -> tuple[type[BaseException], ...]:
    """What a damaged MCAP raises while being read (framing, CRC, decompression)."""
    import zstandard
    from mcap.exceptions import McapError
    from mcap_ros2.decoder import McapROS2DecodeError
    try:      # a schema with an empty or malformed type name
        from mcap_ros2._vendor.rosidl_adapter.parser import InvalidSpecification
    except ImportError:                     # pragma: no cover - layout of mcap_ros2
        InvalidSpecification = McapROS2DecodeError  # noqa: N806
    return (McapError, McapROS2DecodeError, InvalidSpecification, EOFError, ValueError,
            KeyError, AssertionError, struct.error, zstandard.ZstdError)


def read(bag: str | Path, topics: set[str] | None = None,
         validate_crcs: bool = True) -> Iterator[Message]:
    """Decoded messages in log-time order (chunk CRCs checked); BagError on a bad file.

    A bag directory with a ``metadata.yaml`` has it checked against the MCAP first (see
    `info`). A generator: the errors are raised while iterating.

    Parameters
    ----------
    bag : str or Path
        A bag directory, or an MCAP file.
    topics : set of str, optional
        Only the messages of these topics; None (or empty) reads every topic.
    validate_crcs : bool, default True
        Check the CRCs while reading.

    Yields
    ------
    Message
        One decoded message, with its raw CDR data, log time and publish time [ns].

    Raises
    ------
    BagError
        When the bag is missing or is not an MCAP file, when its metadata.yaml is malformed
        or disagrees with the MCAP, or when the MCAP is unreadable, truncated or corrupted.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = mcap_file(bag)
    _check_magic(path)
    if Path(bag).is_dir() and (Path(bag) / 'metadata.yaml').exists():
        info(bag)                               # refuses metadata that disagrees with the MCAP
    try:
        with open(path, 'rb') as fh:
            reader = make_reader(fh, validate_crcs=validate_crcs,
                                 decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                    topics=sorted(topics) if topics else None, log_time_order=True):
                yield Message(channel.topic, schema.name if schema else '', message.log_time,
                              decoded, message.data, message.publish_time)
    except _decode_errors() as exc:
        raise BagError(f'{path}: unreadable, truncated or corrupted MCAP '
                       f'({type(exc).__name__}: {exc}); an unfinished recording can be '
                       'rescued with: fluid-ros bag-recover BAG OUT') from None
    except OSError as exc:                      # e.g. EINVAL: seeking in a stub file
        raise BagError(f'{path}: unreadable MCAP ({exc.strerror})') from None


def info(bag: str | Path) -> dict[str, Any]:
    """The bag's metadata.yaml (``rosbag2_bagfile_information``), checked to exist.

    Its per-topic message counts are also checked against the MCAP's summary, when the
    MCAP has one (an unfinished file has none and is not compared).

    Parameters
    ----------
    bag : str or Path
        A bag directory, or an MCAP file (its directory's metadata.yaml is read).

    Returns
    -------
    dict
        The ``rosbag2_bagfile_information`` mapping.

    Raises
    ------
    BagError
        When metadata.yaml is missing or malformed, when the MCAP file cannot be found or
        is not an MCAP file, or when the metadata's per-topic counts disagree with the
        MCAP's.
    """
    p = Path(bag)
    meta = (p if p.is_dir() else p.parent) / 'metadata.yaml'
    try:
        doc = yaml.load(meta.read_text(encoding='utf-8'), Loader=SAFE_LOADER)  # noqa: S506
        out = doc['rosbag2_bagfile_information']
        claimed = {t['topic_metadata']['name']: int(t['message_count'])
                   for t in out['topics_with_message_count']}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError,
            ValueError) as exc:
        raise BagError(f'{meta}: missing or malformed rosbag2 metadata '
                       f'({type(exc).__name__}: {exc})') from None
    actual = _channel_counts(mcap_file(p))
    if actual is not None and claimed != actual:
        diff = sorted(set(claimed.items()) ^ set(actual.items()))[:3]
        raise BagError(f'{meta}: disagrees with the MCAP it describes (topic, count: {diff}); '
                       'refusing a bag whose metadata lies')
    return out


def _channel_counts(path: Path) -> dict[str, int] | None:
    """Messages per topic from the MCAP summary (None if the file has no summary)."""
    from mcap.reader import make_reader
    _check_magic(path)
    try:
        with open(path, 'rb') as fh:
            summary = make_reader(fh).get_summary()
    except _decode_errors() + (OSError,):
        return None                 # unfinished file: read() reports it with the remedy
    if summary is None or summary.statistics is None:
        return None
    counts = summary.statistics.channel_message_counts
    return {ch.topic: int(counts.get(cid, 0)) for cid, ch in summary.channels.items()}


def records_of(bag: str | Path, name: str) -> list[dict[str, str]]:
    """The MCAP metadata records called ``name`` (e.g. ``rosbag2``, ``fluid_ros``).

    Parameters
    ----------
    bag : str or Path
        A bag directory, or an MCAP file.
    name : str
        The metadata record's name.

    Returns
    -------
    list of dict
        Each record's key-value pairs, in file order; empty if there is none.

    Raises
    ------
    BagError
        When the bag is missing, is not an MCAP file, or cannot be read.
    """
    from mcap.reader import make_reader
    path = mcap_file(bag)
    _check_magic(path)
    try:
        with open(path, 'rb') as fh:
            return [dict(m.metadata) for m in make_reader(fh).iter_metadata() if m.name == name]
    except _decode_errors() + (OSError,) as exc:
        raise BagError(f'{path}: unreadable MCAP ({type(exc).__name__}: {exc})') from None


def recover(src: str | Path, dst: str | Path) -> dict[str, int]:
    """Rewrite every complete record of a (possibly unfinished) bag into a new, complete bag.

    Streams the file from the start and stops at the first incomplete or corrupt record:
    after a SIGKILL that is the chunk that was being written. Schemas, channels, messages
    and metadata records are copied; the old ``rosbag2`` record is not (the new bag writes
    its own).

    Parameters
    ----------
    src : str or Path
        The bag to recover: a bag directory, or an MCAP file.
    dst : str or Path
        The new bag directory (must not exist, or be empty).

    Returns
    -------
    dict of str to int
        Per-topic counts: messages recovered per topic.

    Raises
    ------
    BagError
        When ``src`` is missing or is not an MCAP file, when ``dst`` exists and is not
        empty or cannot be written, or when no complete message could be recovered (the
        empty bag is still written to ``dst``).
    """
    from mcap.records import Channel, Metadata, Schema
    from mcap.records import Message as McapMessage
    from mcap.stream_reader import StreamReader
    path = mcap_file(src)
    _check_magic(path)                         # random bytes are not a bag to recover
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    out = BagWriter(Path(dst))
    try:
        with open(path, 'rb') as fh:
            try:
                for rec in StreamReader(fh, skip_magic=False).records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Metadata) and rec.name != 'rosbag2':
                        out.add_record(rec.name, dict(rec.metadata))
                    elif isinstance(rec, McapMessage) and rec.channel_id in channels:
                        ch = channels[rec.channel_id]
                        if ch.topic not in out.topics:
                            out.add_topic(ch.topic, schemas[ch.schema_id].name,
                                          ch.metadata.get('offered_qos_profiles'),
                                          ch.metadata.get('topic_type_hash', ''))
                        out.write(ch.topic, rec.data, rec.log_time, rec.publish_time)
            except _decode_errors():
                pass                                   # the torn tail: stop here
    finally:
        out.close()
    counts = {t.name: t.count for t in out.topics.values()}
    if not counts:
        raise BagError(f'{path}: no complete message to recover (wrote an empty bag to {dst})')
    return counts
