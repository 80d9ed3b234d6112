"""Exports that other tools open: CSV and a PlotJuggler layout.

Exports that other tools open: the aligned signals as CSV (PlotJuggler's "CSV" loader,
pandas, a spreadsheet) and a PlotJuggler layout that plots the paper's signals from it.

The CSV has one row per state step, column ``t`` (the stamp, s) first, then the columns
of ``ndsmc-sim``'s samples.csv in its order (``ndsmc_core.loop.columns_for``), empty
where the step has no such value (an outage), then ``complete``, ``v_applied``,
``loop_latency_ms`` (ms) and ``log_t_<topic>`` receive times relative to the first
state (s), written with 17 significant digits so that it reads back bit-exact.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Dict, List, Sequence
from xml.sax.saxutils import quoteattr

from ndsmc_core import loop, topics
import numpy as np

__all__ = ['signal_columns', 'write_csv', 'write_plotjuggler_layout', 'foxglove_paths',
           'foxglove_layout', 'write_foxglove_layout',
           'PJ_PLOTS']


def signal_columns(signals: Dict[str, np.ndarray], mode: str) -> List[str]:
    """Column order: samples.csv's, then any other signal, sorted."""
    order = [c for c in loop.columns_for(mode) if c in signals]
    return order + sorted(c for c in signals if c not in order)


def write_csv(path: Path, run) -> List[str]:
    """Write the signals of every state step of ``run`` as CSV; return the header.

    One row per state (``run.record``); a value a step does not have (the command of a
    step the controller was down, a lost message) is an empty field, which pandas and
    ``numpy.genfromtxt`` read as NaN. Then ``complete`` (1 where every step topic is
    there: the steps the metrics use), ``v_applied`` (the v the plant applied, from
    /plant/timing; not for a bag without it), ``loop_latency_ms`` (state publication to
    the step's own command, empty where it did not arrive; not without timing) and the
    ``log_t_<topic>`` columns.
    """
    rec = run.record
    cols = signal_columns(rec, run.mode)
    data = [rec[c] for c in cols]
    cols.append('complete')
    data.append(run.complete.astype(float))
    if run.v_applied is not None:
        cols.append('v_applied')
        data.append(run.v_applied)
    if run.latency_ms is not None:
        cols.append('loop_latency_ms')
        data.append(run.latency_ms)
    t0 = run.record_log_ns[topics.STATE.topic][0]
    for topic, ns in run.record_log_ns.items():
        cols.append('log_t_' + topic.strip('/').replace('/', '_'))
        data.append(np.where(ns >= 0, (ns - t0) * 1e-9, np.nan))
    table = np.column_stack(data)
    with Path(path).open('w') as out:
        out.write(','.join(cols) + '\n')
        # In blocks of rows: the text of a whole long run at once took several times
        # its size (a 10 min bag: 120 MB more at the peak of the analysis).
        for start in range(0, len(table), _CSV_BLOCK_ROWS):
            buf = io.StringIO()
            np.savetxt(buf, table[start:start + _CSV_BLOCK_ROWS], fmt='%.17g',
                       delimiter=',')
            # 't' (first) is never missing, so every NaN field follows a comma
            out.write(buf.getvalue().replace(',nan', ','))
    return cols


#: Rows of signals.csv formatted at a time (write_csv).
_CSV_BLOCK_ROWS = 4096


#: PlotJuggler panes: (title, curves); a curve is shown only if it is a CSV column.
PJ_PLOTS = (
    ('output y = x1 (Figs. 6-8)', ('x1', 'x1hat', 'X1hat0')),
    ('x2 (Figs. 9-11)', ('x2', 'x2hat', 'X2hat0', 'xd2')),
    ('s1, s2 (Figs. 12-17)', ('s1', 's2')),
    ('input v (Figs. 18-20)', ('v', 'u')),
    ("u' (Figs. 21-22)", ('udot',)),
    ('uncertainties (Figs. 3-5)', ('g1', 'g1hat', 'g2', 'g2hat')),
    ('loop latency [ms]', ('loop_latency_ms',)),
)
_COLOURS = ('#1f77b4', '#d62728', '#9467bd', '#2ca02c')


def write_plotjuggler_layout(path: Path, csv_name: str, columns: Sequence[str],
                             t_range: Sequence[float]) -> Path:
    """Return a PlotJuggler (3.x) layout: one tab, the panes of PJ_PLOTS, time axis ``t``.

    Open with ``plotjuggler -l <layout> -d <csv>``, or load the layout and accept its
    data file; the CSV path is relative to the layout file.
    """
    cols = set(columns)
    panes = [(title, [c for c in curves if c in cols]) for title, curves in PJ_PLOTS]
    panes = [(title, curves) for title, curves in panes if curves]
    sizes = ';'.join([f'{1.0 / len(panes):.6f}'] * len(panes))
    lo, hi = float(t_range[0]), float(t_range[-1])
    out = ["<?xml version='1.0' encoding='UTF-8'?>",
           '<root>',
           ' <tabbed_widget name="Main Window" parent="main_window">',
           '  <Tab tab_name="ndsmc" containers="1">',
           '   <Container>',
           f'    <DockSplitter orientation="-" count="{len(panes)}" sizes="{sizes}">']
    for title, curves in panes:
        out.append(f'     <DockArea name={quoteattr(title)}>')
        out.append('      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">')
        out.append(f'       <range left="{lo:.6g}" right="{hi:.6g}" top="1" bottom="-1"/>')
        out.append('       <limitY/>')
        for i, c in enumerate(curves):
            out.append(f'       <curve name={quoteattr(c)} color="{_COLOURS[i % 4]}"/>')
        out.append('      </plot>')
        out.append('     </DockArea>')
    out += ['    </DockSplitter>',
            '   </Container>',
            '  </Tab>',
            '  <currentTabIndex index="0"/>',
            ' </tabbed_widget>',
            ' <use_relative_time_offset enabled="0"/>',
            ' <Plugins>',
            '  <plugin ID="DataLoad CSV">',
            '   <default time_axis="t" delimiter="0"/>',
            '  </plugin>',
            ' </Plugins>',
            ' <previouslyLoaded_Datafiles>',
            f'  <fileInfo filename={quoteattr(csv_name)} prefix="">',
            '   <plugin ID="DataLoad CSV">',
            '    <parameters time_axis="t" delimiter="0"/>',
            '   </plugin>',
            '  </fileInfo>',
            ' </previouslyLoaded_Datafiles>',
            '</root>', '']
    Path(path).write_text('\n'.join(out))
    return Path(path)


def foxglove_paths(run) -> List[tuple]:
    """(signal, Foxglove/PlotJuggler-ROS message path) for every field in the bag.

    Float64MultiArray has no named fields: a plot in Foxglove (or PlotJuggler's ROS 2
    bag loader) addresses ``<topic>.data[i]``; ``i`` comes from the layout, never guessed.
    """
    rows = []
    for topic, td in run.topics.items():
        for i, name in enumerate(td.layout.fields):
            rows.append((name, f'{topic}.data[{i}]'))
    return rows


def foxglove_layout(paths: Sequence[tuple]) -> dict:
    """Return a Foxglove layout of the panes of PJ_PLOTS over the bag's topics.

    The JSON of Foxglove's *Layout -> Import from file*: one Plot panel per pane,
    stacked, each curve the message path of :func:`foxglove_paths` (``<topic>.data[i]``)
    against the receive (log) time; a curve the bag lacks is left out, a pane without
    curves too.
    """
    where = dict(paths)
    config, ids = {}, []
    for k, (title, curves) in enumerate(PJ_PLOTS):
        lines = [{'value': where[c], 'enabled': True, 'timestampMethod': 'receiveTime',
                  'label': c, 'color': _COLOURS[i % 4]}
                 for i, c in enumerate(c for c in curves if c in where)]
        if not lines:
            continue
        pid = f'Plot!ndsmc{k}'
        config[pid] = {'title': title, 'paths': lines, 'showXAxisLabels': True,
                       'showYAxisLabels': True, 'showLegend': True,
                       'legendDisplay': 'floating', 'isSynced': True,
                       'xAxisVal': 'timestamp'}
        ids.append(pid)

    def stack(rest):                 # equal heights: the first gets 1/len of the column
        if len(rest) == 1:
            return rest[0]
        return {'first': rest[0], 'second': stack(rest[1:]), 'direction': 'column',
                'splitPercentage': 100.0 / len(rest)}

    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'linkedGlobalVariables': [],
            'playbackConfig': {'speed': 1, 'messageOrder': 'receiveTime'},
            'layout': stack(ids) if ids else None}


def write_foxglove_layout(path: Path, run) -> Path:
    """Write :func:`foxglove_layout` of a run's bag to ``path`` (JSON)."""
    import json
    Path(path).write_text(json.dumps(foxglove_layout(foxglove_paths(run)), indent=1) + '\n')
    return Path(path)
