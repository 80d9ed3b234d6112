"""Low-level rosbag2 helpers shared by the recorder, replay and ``ndsmc-bag``; no ROS import.

What lives here
---------------
- The bag layout of a split recording (see docs/bags.md): one bag directory holding
  ``<name>_<i>.mcap`` parts and a ``metadata.yaml`` (rosbag2 version 9) that lists only
  the finished parts; it is rewritten atomically after every finished part.
- :class:`PartWriter`, one MCAP part written through rosbags' MCAP storage writer, with
  the per-file ``rosbag2`` metadata record that lets :func:`reindex` rebuild
  ``metadata.yaml`` (including ``custom_data``) from the MCAP files alone.
- :func:`stamp_of`, the step time t read straight from serialized CDR (element 0 of a
  std_msgs/Float64MultiArray, or a rosgraph_msgs/Clock), without deserializing.
- :class:`GapTracker`, per-topic counts and gaps against the nominal period.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import re
import struct
from typing import Dict, List, Optional, Sequence

import yaml

__all__ = [
    'METADATA_VERSION', 'FLOAT64_MULTIARRAY', 'CLOCK', 'part_name', 'part_index',
    'stamp_of', 'GapTracker', 'TopicEntry', 'FileEntry', 'PartWriter', 'metadata_dict',
    'write_metadata', 'read_metadata', 'scan_part', 'reindex', 'IncompletePart',
    'qos_yaml', 'REPORT_KEY', 'REPORT_FILE', 'stored_file_names',
]

METADATA_VERSION = 9
FLOAT64_MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
CLOCK = 'rosgraph_msgs/msg/Clock'
#: custom_data key and sidecar file holding the recorder's per-topic count/gap report.
REPORT_KEY = 'ndsmc.recording_report'
REPORT_FILE = 'recording_report.json'
_PART_RE = re.compile(r'^(?P<stem>.+)_(?P<index>\d+)\.mcap$')


def stored_file_names(paths: Sequence[str], base: Optional[Path] = None) -> List[str]:
    """Names under which a bag stores the texts of these files (``params:<name>``).

    A bag must not carry the recording machine's absolute paths: a file below ``base``
    (default the working directory, the repository for ``run_loop.sh``) is named by its
    path relative to it, any other by its file name; a name taken already gets `` (2)``,
    `` (3)``... Order and count follow ``paths``.
    """
    base = Path.cwd() if base is None else Path(base)
    base = base.resolve()
    out: List[str] = []
    for p in paths:
        full = Path(p).resolve()
        try:
            name = full.relative_to(base).as_posix()
        except ValueError:
            name = full.name
        stem, k = name, 2
        while name in out:
            name, k = f'{stem} ({k})', k + 1
        out.append(name)
    return out


def part_name(bag_name: str, index: int) -> str:
    """File name of part ``index`` of bag ``bag_name`` (rosbag2's split naming)."""
    return f'{bag_name}_{index}.mcap'


def part_index(file_name: str) -> Optional[int]:
    """Split index of a part file name, or None if it is not ``<name>_<i>.mcap``."""
    m = _PART_RE.match(file_name)
    return int(m.group('index')) if m else None


# --------------------------------------------------------------------------- stamps

def _float64_multiarray_t(data) -> Optional[float]:
    """Element 0 of a CDR-serialized std_msgs/Float64MultiArray, or None if empty."""
    if len(data) < 12:
        return None
    end = '<' if data[1] == 1 else '>'
    # CDR alignment is relative to the byte after the 4-byte encapsulation header.
    pos = 4
    (ndim,) = struct.unpack_from(end + 'I', data, pos)
    pos += 4
    for _ in range(ndim):
        (slen,) = struct.unpack_from(end + 'I', data, pos)
        pos += 4 + slen
        pos += (-(pos - 4)) % 4
        pos += 8  # size, stride
    pos += 4  # data_offset
    (n,) = struct.unpack_from(end + 'I', data, pos)
    pos += 4
    if n == 0:
        return None
    pos += (-(pos - 4)) % 8
    return struct.unpack_from(end + 'd', data, pos)[0]


def _clock_t(data) -> Optional[float]:
    if len(data) < 12:
        return None
    end = '<' if data[1] == 1 else '>'
    sec, nsec = struct.unpack_from(end + 'iI', data, 4)
    return sec + nsec * 1e-9


_STAMP_READERS = {FLOAT64_MULTIARRAY: _float64_multiarray_t, CLOCK: _clock_t}


def stamp_of(msgtype: str, data) -> Optional[float]:
    """Return the time a message carries (ndsmc step time t, or the /clock value), or None.

    Parameters
    ----------
    msgtype : str
        ROS type name, e.g. ``std_msgs/msg/Float64MultiArray``.
    data : bytes-like
        The CDR-serialized message.

    Returns
    -------
    float or None
        Seconds; None if the type carries no time this module knows, or the message is
        empty or malformed.
    """
    reader = _STAMP_READERS.get(msgtype)
    if reader is None:
        return None
    try:
        return reader(data)
    except struct.error:
        return None


# --------------------------------------------------------------------------- gaps

@dataclass
class GapTracker:
    """Count messages of one topic and find gaps against a nominal period.

    A gap is a step between consecutive times larger than 1.5 periods; it misses
    ``round(step / period) - 1`` messages. A message older than the last one that falls
    into a gap (delivered late) splits that gap and is counted as ``late``; any other
    time going backwards or repeating is counted as ``non_increasing``.

    Parameters
    ----------
    period : float
        Nominal period in seconds (10 ms for the 100 Hz loop).
    source : str
        What the times are: ``'stamp'`` (message stamps t) or ``'receive'`` (log times).
    """

    period: float
    source: str = 'stamp'
    count: int = 0
    first: Optional[float] = None
    last: Optional[float] = None
    late: int = 0
    non_increasing: int = 0
    max_step: float = 0.0
    intervals: List[List[float]] = field(default_factory=list)
    max_listed: int = 20
    max_intervals: int = 100_000
    _skip_next: bool = False

    def restart(self) -> None:
        """Do not judge the next step (recording resumed after a pause)."""
        self._skip_next = True

    def _missing(self, a: float, b: float) -> int:
        step = b - a
        return int(round(step / self.period)) - 1 if step > 1.5 * self.period else 0

    def update(self, t: float) -> None:
        self.count += 1
        if self.first is None:
            self.first = self.last = t
            return
        if self._skip_next:
            self._skip_next = False
            self.last = max(self.last, t)
            return
        step = t - self.last
        if step <= 0.0:
            for i, (a, b) in enumerate(self.intervals):
                if a < t < b:
                    self.late += 1
                    split = [[a, t], [t, b]]
                    self.intervals[i:i + 1] = [g for g in split if self._missing(*g)]
                    return
            self.non_increasing += 1
            return
        self.max_step = max(self.max_step, step)
        if self._missing(self.last, t) and len(self.intervals) < self.max_intervals:
            self.intervals.append([self.last, t])
        self.last = t

    def report(self) -> dict:
        """JSON-ready summary of this topic."""
        span = (self.last - self.first) if self.count > 1 else 0.0
        rate = (self.count - 1) / span if span > 0 else None
        periodic = self.source == 'stamp' or (
            rate is not None and 0.5 / self.period <= rate <= 1.5 / self.period)
        missing = sum(self._missing(a, b) for a, b in self.intervals)
        return {
            'count': self.count,
            'time_source': self.source,
            'first': self.first,
            'last': self.last,
            'rate_hz': rate,
            'periodic': periodic,
            'gaps': len(self.intervals) if periodic else None,
            'missing': missing if periodic else None,
            'max_interval_s': self.max_step,
            'late': self.late,
            'non_increasing': self.non_increasing,
            'gap_list': ([[round(a, 9), round(b, 9)] for a, b in self.intervals[:self.max_listed]]
                         if periodic else []),
        }


# --------------------------------------------------------------------------- metadata

@dataclass
class TopicEntry:
    """One topic of a bag: what ``topics_with_message_count`` lists."""

    name: str
    type: str  # noqa: A003 (rosbag2's metadata field name)
    type_description_hash: str
    offered_qos_profiles: List[dict]
    message_count: int = 0
    serialization_format: str = 'cdr'

    def as_dict(self) -> dict:
        return {
            'topic_metadata': {
                'name': self.name,
                'type': self.type,
                'serialization_format': self.serialization_format,
                'offered_qos_profiles': list(self.offered_qos_profiles),
                'type_description_hash': self.type_description_hash,
            },
            'message_count': self.message_count,
        }


@dataclass
class FileEntry:
    """One finished part: what ``files`` lists."""

    path: str
    start_ns: int
    duration_ns: int
    message_count: int

    def as_dict(self) -> dict:
        return {
            'path': self.path,
            'starting_time': {'nanoseconds_since_epoch': self.start_ns},
            'duration': {'nanoseconds': self.duration_ns},
            'message_count': self.message_count,
        }


def qos_yaml(profiles: Sequence[dict]) -> str:
    """Return the offered_qos_profiles string of an MCAP channel (a YAML list, as rosbag2 v9)."""
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def metadata_dict(files: Sequence[FileEntry], topics: Sequence[TopicEntry],
                  custom_data: Dict[str, str], ros_distro: str = 'jazzy') -> dict:
    """Return the content of ``rosbag2_bagfile_information`` for the given finished parts."""
    with_msgs = [f for f in files if f.message_count > 0]
    if with_msgs:
        start = min(f.start_ns for f in with_msgs)
        end = max(f.start_ns + f.duration_ns for f in with_msgs)
    else:
        start = end = 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [t.as_dict() for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [f.as_dict() for f in files],
        'custom_data': {str(k): str(v) for k, v in custom_data.items()},
        'ros_distro': ros_distro,
    }


def write_metadata(bag_dir: Path, info: dict) -> None:
    """Write ``metadata.yaml`` atomically (temporary file, fsync, rename)."""
    bag_dir = Path(bag_dir)
    text = yaml.safe_dump({'rosbag2_bagfile_information': info},
                          default_flow_style=False, sort_keys=False)
    tmp = bag_dir / 'metadata.yaml.tmp'
    with open(tmp, 'w', encoding='utf8') as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, bag_dir / 'metadata.yaml')


def read_metadata(bag_dir: Path) -> dict:
    """``rosbag2_bagfile_information`` of a bag directory."""
    path = Path(bag_dir) / 'metadata.yaml'
    if not path.is_file():
        raise FileNotFoundError(f'{bag_dir}: no metadata.yaml (try `ndsmc-bag reindex {bag_dir}`)')
    with open(path, encoding='utf8') as fh:
        doc = yaml.safe_load(fh)
    if not isinstance(doc, dict) or 'rosbag2_bagfile_information' not in doc:
        raise ValueError(f'{path}: not a rosbag2 metadata file')
    return doc['rosbag2_bagfile_information']


# --------------------------------------------------------------------------- writing

class PartWriter:
    """One MCAP part file of a bag, written with rosbags' MCAP storage writer.

    rosbags' writer names its file after its directory; the part is opened in a
    scratch directory and renamed into the bag directory at once (the open file
    descriptor follows the rename), so the open part is visible under its final name,
    as with rosbag2. Until :meth:`close` the messages sit in the writer's memory (it
    flushes a chunk every 1 MiB): a killed recorder loses the open part, never a
    finished one.

    Parameters
    ----------
    bag_dir : Path
        The bag directory (must exist).
    file_name : str
        Part file name, e.g. ``run_3.mcap``.
    """

    def __init__(self, bag_dir: Path, file_name: str):
        from rosbags.rosbag2.enums import CompressionMode
        from rosbags.rosbag2.storage_mcap import McapWriter

        self.bag_dir = Path(bag_dir)
        self.file_name = file_name
        self.path = self.bag_dir / file_name
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists already, not overwriting')
        scratch = self.bag_dir / ('.open_' + file_name[:-len('.mcap')])
        scratch.mkdir()
        self._storage = McapWriter(scratch, CompressionMode.NONE)
        os.replace(self._storage.path, self.path)
        scratch.rmdir()
        self._storage.path = self.path
        self._conns: Dict[str, object] = {}
        self._types: set = set()
        self.counts: Dict[str, int] = {}
        self.start_ns: Optional[int] = None
        self.end_ns: Optional[int] = None

    def has_topic(self, topic: str) -> bool:
        return topic in self._conns

    def add_topic(self, topic: TopicEntry, msgdef: str) -> None:
        """Write the schema (once per type) and the channel of ``topic``."""
        from rosbags.interfaces import (
            Connection, ConnectionExtRosbag2, MessageDefinition, MessageDefinitionFormat)

        fmt = (MessageDefinitionFormat.IDL if msgdef.startswith('=' * 80 + '\nIDL: ')
               else MessageDefinitionFormat.MSG)
        conn = Connection(
            id=len(self._conns) + 1, topic=topic.name, msgtype=topic.type,
            msgdef=MessageDefinition(fmt, msgdef), digest=topic.type_description_hash,
            msgcount=0,
            ext=ConnectionExtRosbag2(serialization_format=topic.serialization_format,
                                     offered_qos_profiles=[]),
            owner=self)
        if topic.type not in self._types:
            self._storage.add_msgtype(conn)
            self._types.add(topic.type)
        self._storage.add_connection(conn, qos_yaml(topic.offered_qos_profiles))
        self._conns[topic.name] = conn
        self.counts[topic.name] = 0

    def write(self, topic: str, log_time_ns: int, data) -> None:
        self._storage.write(self._conns[topic], log_time_ns, data)
        self.counts[topic] += 1
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if self.end_ns is None or log_time_ns > self.end_ns:
            self.end_ns = log_time_ns

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def entry(self) -> FileEntry:
        start = self.start_ns or 0
        return FileEntry(self.file_name, start, (self.end_ns or start) - start,
                         self.message_count)

    def close(self, topics: Sequence[TopicEntry], custom_data: Dict[str, str]) -> FileEntry:
        """Finish the file (summary, statistics, footer) and fsync it.

        ``topics`` and ``custom_data`` go into the file's own ``rosbag2`` metadata
        record (counts of this part only), as rosbag2's MCAP storage does.
        """
        entry = self.entry()
        own = [TopicEntry(t.name, t.type, t.type_description_hash, t.offered_qos_profiles,
                          self.counts.get(t.name, 0), t.serialization_format)
               for t in topics if t.name in self._conns]
        info = metadata_dict([entry], own, custom_data)
        text = yaml.safe_dump(info, default_flow_style=False, sort_keys=False).strip()
        self._storage.close(METADATA_VERSION, text)
        with open(self.path, 'rb+') as fh:
            os.fsync(fh.fileno())
        return entry

    def abort(self) -> None:
        self._storage.abort()


# --------------------------------------------------------------------------- reindex

class IncompletePart(ValueError):
    """An MCAP part without a readable summary (the recorder was killed while it was open)."""


@dataclass
class PartScan:
    """What a finished MCAP part holds, read from its summary."""

    entry: FileEntry
    topics: List[TopicEntry]
    custom_data: Dict[str, str]


def scan_part(path: Path) -> PartScan:
    """Read a part's summary with the ``mcap`` library (independent of the writer).

    Raises
    ------
    IncompletePart
        If the file has no footer or summary, i.e. it was never closed.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    with open(path, 'rb') as fh:
        try:
            reader = make_reader(fh)
            summary = reader.get_summary()
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
        except (McapError, struct.error, EOFError, ValueError) as err:
            raise IncompletePart(f'{path.name}: not a finished MCAP file ({err})') from None
    if summary is None or summary.statistics is None:
        raise IncompletePart(f'{path.name}: no summary/statistics (never closed)')
    stats = summary.statistics
    embedded = {}
    if 'rosbag2' in meta:
        try:
            embedded = yaml.safe_load(meta['rosbag2'].get('serialized_metadata', '')) or {}
        except yaml.YAMLError:
            embedded = {}
    hashes = {t['topic_metadata']['name']: t['topic_metadata'].get('type_description_hash', '')
              for t in embedded.get('topics_with_message_count', []) or []}
    topics = []
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        qos_text = ch.metadata.get('offered_qos_profiles', '')
        qos = yaml.safe_load(qos_text) if qos_text else []
        topics.append(TopicEntry(
            ch.topic, schema.name if schema else '',
            hashes.get(ch.topic, ch.metadata.get('topic_type_hash', '')),
            qos if isinstance(qos, list) else [],
            stats.channel_message_counts.get(cid, 0), ch.message_encoding))
    count = stats.message_count
    start = stats.message_start_time if count else 0
    duration = (stats.message_end_time - stats.message_start_time) if count else 0
    return PartScan(FileEntry(path.name, start, duration, count), topics,
                    dict(embedded.get('custom_data') or {}))


def reindex(bag_dir: Path) -> dict:
    """Rebuild ``metadata.yaml`` of a bag directory from its MCAP parts.

    Every finished part is listed, in split order; a part that was never closed
    (killed recorder) is reported and left out. ``custom_data`` comes from the
    existing ``metadata.yaml`` if readable, else from the last finished part's own
    ``rosbag2`` metadata record.

    Returns
    -------
    dict
        ``{'metadata': <new info>, 'included': [...], 'skipped': {file: reason}}``.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise FileNotFoundError(f'{bag_dir}: not a directory')
    files = [p for p in bag_dir.iterdir() if p.suffix == '.mcap' and p.is_file()]
    files.sort(key=lambda p: (part_index(p.name) is None, part_index(p.name) or 0, p.name))
    scans, skipped = [], {}
    for p in files:
        try:
            scans.append(scan_part(p))
        except IncompletePart as err:
            skipped[p.name] = str(err)
    topics: Dict[str, TopicEntry] = {}
    for s in scans:
        for t in s.topics:
            if t.name in topics:
                topics[t.name].message_count += t.message_count
                if t.offered_qos_profiles:
                    topics[t.name].offered_qos_profiles = t.offered_qos_profiles
            else:
                topics[t.name] = TopicEntry(t.name, t.type, t.type_description_hash,
                                            list(t.offered_qos_profiles), t.message_count,
                                            t.serialization_format)
    custom: Dict[str, str] = {}
    try:
        custom = dict(read_metadata(bag_dir).get('custom_data') or {})
    except (FileNotFoundError, ValueError, yaml.YAMLError):
        for s in scans:
            custom.update(s.custom_data)
    if skipped:
        custom['ndsmc.reindex_skipped'] = json.dumps(skipped, sort_keys=True)
    else:
        custom.pop('ndsmc.reindex_skipped', None)
    info = metadata_dict([s.entry for s in scans], [topics[k] for k in sorted(topics)], custom)
    write_metadata(bag_dir, info)
    return {'metadata': info, 'included': [s.entry.path for s in scans], 'skipped': skipped}


def human_size(n: float) -> str:
    """Bytes as rosbag2 prints them (B, KiB, MiB, GiB)."""
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{int(n)} B'
        n /= 1024.0
    return f'{n:.1f} GiB'
