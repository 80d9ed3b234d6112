"""report.md of one run and of a comparison, readable on its own.

report.md of one run and of a comparison: readable on its own (metrics table with
units and definitions, paper thresholds, message counts, figures linked with their
paper figure numbers, how to open the data in PlotJuggler and Foxglove).
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from ndsmc_core import metrics as core_metrics

from .figures.common import MODE_NAMES

__all__ = ['METRIC_INFO', 'PAPER_THRESHOLDS', 'run_report', 'comparison_report', 'fmt']

#: Unit and one-line definition of each key (docs/metrics.md is the definition).
METRIC_INFO: Dict[str, tuple] = {
    'mode': ('', 'controller mode'),
    'duration_s': ('s', 'run duration T'),
    'samples': ('', 'control steps in the record'),
    'y_tail_max': ('', 'max |x1| over the tail'),
    'y_iae': ('s', 'integral of |x1| dt over the run'),
    's1_tail_max': ('', 'max |s1| over the tail'),
    's2_tail_max': ('', 'max |s2| over the tail'),
    'reach_time_s1': ('s', 'first t after which |s1| <= 0.05 to the end'),
    'reach_time_s2': ('s', 'first t after which |s2| <= 0.05 to the end'),
    's1_true_tail_max': ('', 'max |s1| over the tail on the true state and derivatives '
                             '(needs the true g)'),
    's2_true_tail_max': ('', 'max |s2| over the tail on the true state and derivatives '
                             '(needs the true g)'),
    'v_tail_tv': ('', 'total variation of v over the tail (chattering index)'),
    'u_tail_tv': ('', 'total variation of u over the tail'),
    'v_max_abs': ('', 'max |v| over the run (control effort)'),
    'obs_err_tail_max': ('', 'max over the tail of max(|x1 - x1hat|, |x2 - x2hat|), '
                             'observer used by the controller'),
    'ghat_err_tail_rms': ('', 'RMS over the tail of g - ghat (needs the true g)'),
    'loop_latency_ms_p50': ('ms', 'state publication to command arrival, median'),
    'loop_latency_ms_p99': ('ms', 'state publication to command arrival, 99th percentile'),
    'loop_latency_ms_max': ('ms', 'state publication to command arrival, max'),
    'period_jitter_ms_p99': ('ms', '99th percentile of |state period - dt|'),
    'deadline_misses': ('', 'steps whose command had not arrived when the next began'),
    'messages_expected': ('', 'one per step per ndsmc topic over the run'),
    'messages_recorded': ('', 'messages of the ndsmc topics in the bag'),
}

#: metrics.md, "Paper settings and the thresholds" (10 s, paper gains): key -> limit.
PAPER_THRESHOLDS = {
    'smc': {'y_tail_max': 0.01, 's1_tail_max': 0.02, 's2_tail_max': 0.02},
    'dsmc': {'y_tail_max': 0.01, 's1_tail_max': 0.02, 's2_tail_max': 0.02, 'v_tail_tv': 60.0},
    'dsmc_ltro': {'y_tail_max': 0.005, 's1_tail_max': 0.02, 's2_tail_max': 0.02,
                  'v_tail_tv': 60.0},
}
#: SMC's v_tail_tv must be at least this many times DSMC's (metrics.md).
SMC_OVER_DSMC_TV = 50.0


def fmt(value) -> str:
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def _md(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace('|', '\\|')


def _utc(ns: Optional[int]) -> str:
    if ns is None:
        return 'n/a'
    if ns < 10 ** 17:  # before 1973: the recorder ran on sim time (/clock, lockstep)
        return f'{ns * 1e-9:.3f} s sim time'
    dt = datetime.datetime.fromtimestamp(ns * 1e-9, tz=datetime.timezone.utc)
    return dt.strftime('%Y-%m-%d %H:%M:%S.%f UTC')


def _threshold_cell(mode: str, key: str, value) -> str:
    lim = PAPER_THRESHOLDS.get(mode, {}).get(key)
    if lim is None:
        return ''
    if value is None:
        return f'<= {lim:g}: n/a'
    return f'<= {lim:g}: {"pass" if value <= lim else "FAIL"}'


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path, start)).as_posix()


def _rejected_section(rejected: Dict[str, Dict[str, int]]) -> List[str]:
    from ndsmc_bag.bagread import REJECT_REASONS
    lines = ['## Messages rejected', '',
             'Left out of the analysis (also in metrics.json, `messages_rejected`); the '
             'metrics and figures are those of the other messages.', '',
             '| topic | reason | count | meaning |', '| --- | --- | ---: | --- |']
    for topic, reasons in rejected.items():
        for reason, count in reasons.items():
            lines.append(f'| `{topic}` | `{reason}` | {count} | '
                         f'{_md(REJECT_REASONS.get(reason, ""))} |')
    return lines + ['']


def _outage_section(gaps: Sequence[dict], outages: Sequence[dict]) -> List[str]:
    lines = ['## Gaps and outages', '']
    if outages:
        lines += ['Node outages (from `events.json` of `run_loop.sh --respawn`); shaded red '
                  'on the time-series figures.', '',
                  '| node | died at t | how | restarted | came back at t |',
                  '| --- | ---: | --- | --- | ---: |']
        for o in outages:
            how = o.get('signal') or f'exit status {o.get("exit_status")}'
            restarted = _utc(int(o['restarted_wall'] * 1e9)) if isinstance(
                o.get('restarted_wall'), (int, float)) else 'no'
            lines.append(f'| {o["node"]} | {fmt(o["t_died"])} s | {_md(how)} | {restarted} | '
                         f'{fmt(o["t_back"]) + " s" if o["back"] else "never"} |')
        lines.append('')
    if gaps:
        lines += ['Gaps found in the stamps themselves (at least 3 steps without a message); '
                  'shaded orange on the time-series figures.', '',
                  '| topic | last stamp before | first stamp after | steps missing |',
                  '| --- | ---: | ---: | ---: |']
        for g in gaps:
            lines.append(f'| `{g["topic"]}` | {g["t_from"]:g} s | {g["t_to"]:g} s | '
                         f'{g["steps"]} |')
        lines.append('')
    return lines


def run_report(out_dir: Path, run, metrics: Dict, figures: List[dict], csv_name: str,
               layout_name: Optional[str], foxglove: Sequence[tuple], t_tail,
               gaps: Sequence[dict] = (), outages: Sequence[dict] = (), *,
               events: Sequence[Dict] = (), segments: Optional[Sequence[Dict]] = None,
               foxglove_layout: Optional[str] = None) -> Path:
    """Write ``out_dir/report.md`` for one run (with its gaps, change log, segments)."""
    mode = run.mode
    lines = [f'# Run `{run.name}`: {MODE_NAMES.get(mode, mode)}', '']
    lines += [
        f'Analysis of the rosbag2 bag `{run.path}` by `ndsmc-analyze` '
        f'({datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}).', '',
        '| | |', '| --- | --- |',
        f'| mode | `{mode}` |',
        f'| steps analysed | {run.steps} (t = {run.signals["t"][0]:g} .. '
        f'{run.signals["t"][-1]:g} s, dt = {run.dt:g} s) |',
        f'| recorded | {_utc(run.bag.get("start_ns"))} to {_utc(run.bag.get("end_ns"))} |',
        f'| storage | {len(run.bag["storage_files"])} file(s), '
        f'{run.bag["size_bytes"] / 1e6:.2f} MB |',
        f'| true g recorded | {"yes (simulator)" if run.has_truth else "no (hardware?)"} |',
        f'| timing from | {run.timing_source or "none"} |',
        f'| tail | t >= {fmt(t_tail) if t_tail is not None else "T/2 (default)"} |',
        '',
    ]
    if run.warnings:
        lines += ['## Warnings', ''] + [f'- {w}' for w in run.warnings] + ['']
    lines += ['## Metrics', '',
              'Computed by `ndsmc_core.metrics.compute_metrics` (definitions: '
              '`docs/metrics.md` of the ndsmc repository); also in [metrics.json](metrics.json). '
              'The threshold '
              'column applies to the paper settings (10 s, paper gains) only.', '',
              '| key | value | unit | definition | paper threshold |',
              '| --- | ---: | --- | --- | --- |']
    for key in core_metrics.KEYS:
        unit, what = METRIC_INFO.get(key, ('', ''))
        lines.append(f'| `{key}` | {fmt(metrics[key])} | {unit} | {_md(what)} | '
                     f'{_threshold_cell(mode, key, metrics[key])} |')
    lines += _changes_section(events, segments)
    lines += ['', '## Messages', '',
              '| topic | expected | recorded | missing | repeated stamps |',
              '| --- | ---: | ---: | ---: | ---: |']
    for topic, c in run.counts['per_topic'].items():
        lines.append(f'| `{topic}` | {c["expected"]} | {c["recorded"]} | '
                     f'{c["expected"] - c["recorded"]} | {c.get("repeated", 0)} |')
    for topic, (typ, cnt) in sorted(run.other_topics.items()):
        lines.append(f'| `{topic}` ({typ}) | - | {cnt} | - | - |')
    lines += ['', f'Expected: one message per step on every ndsmc topic over the '
                  f'{run.counts["steps"]} steps from the first to the last stamp; '
                  f'recorded counts each stamp once, and a message repeating a stamp is '
                  f'counted under repeated stamps (the controller watchdog repeats its '
                  f'safe command for the newest state while its inputs are stale); other '
                  f'topics are listed with their counts only.', '']
    if run.rejected:
        lines += _rejected_section(run.rejected)
    if gaps or outages:
        lines += _outage_section(gaps, outages)
    report = run.custom_data.get('ndsmc.recording_report')
    if report:
        lines += _recorder_report(report)
    lines += ['## Figures', '']
    if not figures:
        lines += ['Not drawn (`ndsmc-analyze --figures` asked for none of this run).', '']
    for f in figures:
        if f['file'] is None:
            lines += [f'### {f["title"]}', '', f'Not drawn: {f["reason"]}.', '']
            continue
        lines += [f'### {f["title"]}', '', f'![{f["title"]}]({f["file"]})', '']
    lines += ['## Data for other tools', '',
              f'- [{csv_name}]({csv_name}): the aligned signals, one row per state step, '
              'column `t` first, a value the step lacks (an outage) empty, `complete` 1 '
              'on the steps the metrics use (PlotJuggler: *Data -> Load -> CSV*, time '
              f'axis `t`; pandas: `pd.read_csv("{csv_name}")`).']
    if layout_name:
        lines.append(f"- [{layout_name}]({layout_name}): PlotJuggler layout of the paper's "
                     f'signals: `plotjuggler -l {layout_name}` (it loads `{csv_name}`).')
    if foxglove_layout:
        lines.append(f'- [{foxglove_layout}]({foxglove_layout}): Foxglove layout of the same '
                     "panes over the bag's topics (*Layout -> Import from file*, then open "
                     "the bag's `.mcap` file).")
    lines += ["- Foxglove / PlotJuggler (ROS 2 bag): open the bag's `.mcap` file(s) directly; "
              'Float64MultiArray fields are `data[i]`:', '',
              '| signal | message path |', '| --- | --- |']
    lines += [f'| `{name}` | `{path}` |' for name, path in foxglove if name != 't']
    lines += ['']
    extra = {k: v for k, v in run.custom_data.items() if k != 'ndsmc.recording_report'}
    if extra:
        lines += ['## Run metadata (custom_data)', '']
        for k, v in sorted(extra.items()):
            if '\n' in v or len(v) > 100:
                lines += [f'<details><summary><code>{k}</code></summary>', '', '```',
                          v.rstrip('\n'), '```', '', '</details>', '']
            else:
                lines.append(f'- `{k}`: `{v}`')
        lines.append('')
    path = out_dir / 'report.md'
    path.write_text('\n'.join(lines))
    return path


#: Metrics shown per segment in report.md (all of them are in metrics.json).
SEGMENT_KEYS = ('y_tail_max', 's1_tail_max', 's2_tail_max', 'v_tail_tv', 'v_max_abs',
                'obs_err_tail_max')


def _changes_section(events: Sequence[Dict], segments: Optional[Sequence[Dict]]
                     ) -> List[str]:
    from ndsmc_core import events as core_events
    if not events:
        return []
    lines = ['', '## Changes during the run', '',
             "From the nodes' change logs (`/<node>/events`) and `/parameter_events`; "
             'each is a dashed marker on the time-series figures.', '',
             '| t [s] | node | kind | what | command jump at the switch | source |',
             '| ---: | --- | --- | --- | --- | --- |']
    for e in events:
        jump = ''
        if e.get('kind') == 'switch' and e.get('jump') is not None:
            jump = f'{fmt(e["jump"])} (bound {fmt(e.get("jump_bound"))})'
        what = core_events.label(e)
        if e.get('kind') == 'refused':
            what += f': refused, {e.get("reason", "")}'
        t = fmt(e.get('t')) + (' (approx.)' if e.get('approximate') else '')
        lines.append(f'| {t} | `{e.get("node", "")}` | {e.get("kind")} | {_md(what)} | '
                     f'{jump} | {_md(str(e.get("source", "")))} |')
    if segments:
        lines += ['', '### Segments', '',
                  'Metrics of each segment between changes, in its own mode, tail = its '
                  'second half (`segments` in metrics.json); dv = v_k - v_(k-1) at the first '
                  'step of the segment.', '',
                  '| # | t [s] | mode | ' + ' | '.join(f'`{k}`' for k in SEGMENT_KEYS)
                  + ' | jump (bound) | dv |',
                  '| ---: | --- | --- | ' + ' | '.join('---:' for _ in SEGMENT_KEYS)
                  + ' | --- | ---: |']
        for s in segments:
            m = s.get('metrics') or {}
            sw = s.get('switch') or {}
            jb = f'{fmt(sw.get("jump"))} ({fmt(sw.get("jump_bound"))})' if sw else ''
            lines.append(f'| {s["index"]} | {s["t_start"]:g} .. {s["t_end"]:g} | '
                         f'`{s["mode"]}` | '
                         + ' | '.join(fmt(m.get(k)) for k in SEGMENT_KEYS)
                         + f' | {jb} | {fmt(sw.get("dv")) if sw else ""} |')
    return lines


def _recorder_report(text: str) -> List[str]:
    try:
        rep = json.loads(text)
    except ValueError:
        return ['## Recorder report', '', '(unreadable)', '']
    lines = ['## Recorder report (gaps against the nominal period)', '',
             '| topic | count | rate [Hz] | gaps | missing | max interval [s] |',
             '| --- | ---: | ---: | ---: | ---: | ---: |']
    for topic, r in sorted(rep.items()):
        if not isinstance(r, dict):
            continue
        lines.append(f'| `{topic}` | {fmt(r.get("count"))} | {fmt(r.get("rate_hz"))} | '
                     f'{fmt(r.get("gaps"))} | {fmt(r.get("missing"))} | '
                     f'{fmt(r.get("max_interval_s"))} |')
    return lines + ['']


def comparison_report(out_dir: Path, runs: Sequence, metrics: Sequence[Dict],
                      run_dirs: Sequence[Path], figures: List[dict]) -> Path:
    """Write ``out_dir/report.md``: the metrics of every run side by side, overlays."""
    names = [r.name for r in runs]
    lines = ['# Comparison of runs', '',
             f"{len(runs)} runs analysed by `ndsmc-analyze`; each run's own report:", '']
    for r, d in zip(runs, run_dirs):
        lines.append(f'- [{r.name}]({_rel(d / "report.md", out_dir)}) '
                     f'({MODE_NAMES.get(r.mode, r.mode)}, bag `{r.path}`)')
    lines += ['', '## Metrics', '',
              "Per-run values from each run's metrics.json (also in "
              '[comparison_metrics.csv](comparison_metrics.csv)).', '',
              '| key | ' + ' | '.join(f'`{n}`' for n in names) + ' |',
              '| --- |' + ' ---: |' * len(runs)]
    for key in core_metrics.KEYS:
        lines.append(f'| `{key}` | ' + ' | '.join(fmt(m[key]) for m in metrics) + ' |')
    lines += ['']
    lines += _chattering_check(runs, metrics)
    lines += ['## Overlays on aligned time', '',
              "Each run's time axis starts at its first step (t - t0).", '']
    if not figures:
        lines += ['Not drawn (`ndsmc-analyze --figures none`).', '']
    for f in figures:
        lines += [f'### {f["title"]}', '', f'![{f["title"]}]({f["file"]})', '']
    path = out_dir / 'report.md'
    path.write_text('\n'.join(lines))
    return path


def _chattering_check(runs, metrics) -> List[str]:
    smc = [(r, m) for r, m in zip(runs, metrics) if r.mode == 'smc' and m['v_tail_tv']]
    dsmc = [(r, m) for r, m in zip(runs, metrics) if r.mode == 'dsmc' and m['v_tail_tv']]
    if not (smc and dsmc):
        return []
    lines = ['## Chattering: SMC against DSMC', '',
             f"metrics.md (paper settings): SMC's `v_tail_tv` at least {SMC_OVER_DSMC_TV:g} x "
             "DSMC's.", '', '| SMC run | DSMC run | ratio | check |', '| --- | --- | ---: | --- |']
    for rs, ms in smc:
        for rd, md in dsmc:
            ratio = ms['v_tail_tv'] / md['v_tail_tv']
            lines.append(f'| `{rs.name}` | `{rd.name}` | {ratio:.4g} | '
                         f'{"pass" if ratio >= SMC_OVER_DSMC_TV else "FAIL"} |')
    return lines + ['']
