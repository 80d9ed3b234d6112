"""``ndsmc-bag``: inspect, repair and verify rosbag2 MCAP bags without ROS.

Commands
--------
``ndsmc-bag info BAG``
    What ``ros2 bag info`` shows (files, size, storage, duration, start, end, messages,
    topics with type, count and serialization format), then the bag's ``custom_data``
    and the recorder's per-topic count/gap report.
``ndsmc-bag reindex BAG``
    Rebuild ``metadata.yaml`` from the MCAP parts (after a killed recorder, or a lost
    metadata file); parts that were never closed are reported and left out.
``ndsmc-bag verify BAG``
    Check ``metadata.yaml`` against every part's MCAP statistics and decode every
    message with ``mcap-ros2-support``; exit 1 on any mismatch.
"""

from __future__ import annotations

import argparse
import datetime
import json
import signal
import sys
from collections import Counter
from pathlib import Path

from ndsmc_bag import bagmeta

REQUIRED_QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                     'liveliness', 'liveliness_lease_duration',
                     'avoid_ros_namespace_conventions')


def _fmt_time(ns: int) -> str:
    dt = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    frac = f'{ns % 1_000_000_000:09d}'
    return f'{dt:%b %d %Y %H:%M:%S}.{frac} ({ns // 1_000_000_000}.{frac})'


def info_text(bag: Path, show_report: bool = True) -> str:
    """The text ``ndsmc-bag info`` prints for ``bag``."""
    bag = Path(bag)
    meta = bagmeta.read_metadata(bag)
    files = meta.get('relative_file_paths') or []
    size = sum((bag / f).stat().st_size for f in files if (bag / f).exists())
    start = meta['starting_time']['nanoseconds_since_epoch']
    duration = meta['duration']['nanoseconds']
    topics = meta.get('topics_with_message_count') or []
    lines = []
    pad = 19
    lines.append('Files:'.ljust(pad) + (files[0] if files else ''))
    lines += [' ' * pad + f for f in files[1:]]
    lines.append('Bag size:'.ljust(pad) + bagmeta.human_size(size))
    lines.append('Storage id:'.ljust(pad) + str(meta.get('storage_identifier', '')))
    lines.append('ROS Distro:'.ljust(pad) + str(meta.get('ros_distro', '')))
    lines.append('Duration:'.ljust(pad) + f'{duration / 1e9:.9f}s')
    lines.append('Start:'.ljust(pad) + _fmt_time(start))
    lines.append('End:'.ljust(pad) + _fmt_time(start + duration))
    lines.append('Messages:'.ljust(pad) + str(meta.get('message_count', 0)))
    width = max((len(t['topic_metadata']['name']) for t in topics), default=0)
    twidth = max((len(t['topic_metadata']['type']) for t in topics), default=0)
    cwidth = max((len(str(t['message_count'])) for t in topics), default=0)
    for i, t in enumerate(topics):
        md = t['topic_metadata']
        head = 'Topic information:'.ljust(pad) if i == 0 else ' ' * pad
        lines.append(
            f'{head}Topic: {md["name"]:<{width}} | Type: {md["type"]:<{twidth}} | '
            f'Count: {t["message_count"]:<{cwidth}} | '
            f'Serialization Format: {md["serialization_format"]}')
    if not topics:
        lines.append('Topic information:')
    lines.append('Service:'.ljust(pad) + '0')
    lines.append('Service information: ')
    custom = dict(meta.get('custom_data') or {})
    report = custom.pop(bagmeta.REPORT_KEY, None)
    lines.append('Custom data:' + ('' if custom else ' (none)'))
    for key in sorted(custom):
        value = custom[key]
        if '\n' in value:
            lines.append(f'  {key}: |')
            lines += ['    ' + ln for ln in value.rstrip('\n').split('\n')]
        else:
            lines.append(f'  {key}: {value}')
    if show_report and report:
        lines.append('Recording report (count, gaps against the nominal period):')
        for name, r in sorted(json.loads(report).items()):
            gaps = ('aperiodic' if r.get('missing') is None
                    else f'{r["gaps"]} gaps, {r["missing"]} missing')
            if r.get('late'):
                gaps += f', {r["late"]} delivered late'
            lines.append(f'  {name}: {r["count"]} received, {gaps}, '
                         f'max interval {r["max_interval_s"] * 1e3:.1f} ms '
                         f'({r["time_source"]} times)')
    return '\n'.join(lines)


def verify(bag: Path) -> list:
    """Problems found in ``bag`` (empty if none); see the module docstring."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = Path(bag)
    problems = []
    try:
        meta = bagmeta.read_metadata(bag)
    except (FileNotFoundError, ValueError) as err:
        return [str(err)]
    if meta.get('version') != bagmeta.METADATA_VERSION:
        problems.append(f'metadata version {meta.get("version")}, expected 9')
    if meta.get('storage_identifier') != 'mcap':
        problems.append(f'storage {meta.get("storage_identifier")!r}, expected mcap')
    per_topic = Counter()
    total = 0
    listed = meta.get('relative_file_paths') or []
    if [f['path'] for f in meta.get('files') or []] != listed:
        problems.append('files[] and relative_file_paths differ')
    for entry in meta.get('files') or []:
        path = bag / entry['path']
        try:
            scan = bagmeta.scan_part(path)
        except (bagmeta.IncompletePart, FileNotFoundError) as err:
            problems.append(str(err))
            continue
        if scan.entry.message_count != entry['message_count']:
            problems.append(f'{entry["path"]}: metadata says {entry["message_count"]} '
                            f'messages, MCAP statistics {scan.entry.message_count}')
        decoded = Counter()
        with open(path, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            try:
                for _schema, channel, _msg, _obj in reader.iter_decoded_messages():
                    decoded[channel.topic] += 1
            except Exception as err:  # noqa: BLE001 - any decode failure is a finding
                problems.append(f'{entry["path"]}: decoding failed: {err!r}')
        for t in scan.topics:
            if decoded[t.name] != t.message_count:
                problems.append(f'{entry["path"]} {t.name}: statistics {t.message_count}, '
                                f'decoded {decoded[t.name]}')
        per_topic.update(decoded)
        total += sum(decoded.values())
    if total != meta.get('message_count'):
        problems.append(f'metadata message_count {meta.get("message_count")}, files hold {total}')
    for t in meta.get('topics_with_message_count') or []:
        md = t['topic_metadata']
        name = md['name']
        if per_topic[name] != t['message_count']:
            problems.append(f'{name}: metadata count {t["message_count"]}, '
                            f'files hold {per_topic[name]}')
        qos = md.get('offered_qos_profiles')
        if isinstance(qos, str):
            problems.append(f'{name}: offered_qos_profiles is a string (v8 style), not a list')
        elif t['message_count'] and not qos:
            problems.append(f'{name}: no offered_qos_profiles')
        else:
            for q in qos or []:
                missing = [k for k in REQUIRED_QOS_KEYS if k not in q]
                if missing:
                    problems.append(f'{name}: QoS profile lacks {missing}')
        if not md.get('type_description_hash', '').startswith('RIHS01_'):
            problems.append(f'{name}: empty or invalid type_description_hash')
    return problems


def main(argv=None) -> int:
    if argv is None:
        # As a command: a closed pipe (`| head`) ends it quietly, like other tools.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    ap = argparse.ArgumentParser(prog='ndsmc-bag', description=__doc__.split('\n')[0])
    sub = ap.add_subparsers(dest='cmd', required=True)
    p = sub.add_parser('info', help='what ros2 bag info shows, plus custom_data')
    p.add_argument('bag', type=Path)
    p.add_argument('--no-report', action='store_true', help='leave out the recording report')
    p = sub.add_parser('reindex', help='rebuild metadata.yaml from the MCAP parts')
    p.add_argument('bag', type=Path)
    p = sub.add_parser('verify', help='metadata vs MCAP statistics, decode every message')
    p.add_argument('bag', type=Path)
    a = ap.parse_args(argv)
    try:
        if a.cmd == 'info':
            print(info_text(a.bag, show_report=not a.no_report))
            return 0
        if a.cmd == 'reindex':
            res = bagmeta.reindex(a.bag)
            info = res['metadata']
            print(f'{a.bag}: metadata.yaml rebuilt from {len(res["included"])} part(s), '
                  f'{info["message_count"]} messages')
            for name, why in sorted(res['skipped'].items()):
                print(f'  left out {name}: {why}')
            return 0
        problems = verify(a.bag)
        for prob in problems:
            print(f'FAIL {prob}')
        if not problems:
            print(f'{a.bag}: OK')
        return 1 if problems else 0
    except (FileNotFoundError, ValueError) as err:
        print(f'ndsmc-bag: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
