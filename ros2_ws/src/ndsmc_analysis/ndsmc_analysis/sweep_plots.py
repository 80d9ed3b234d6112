"""Figures of an ``ndsmc-sweep`` output directory, drawn from its runs.csv.

ndsmc_core's sweep imports this module only when figures are wanted, so the core needs
no matplotlib. Also usable alone: ``python -m ndsmc_analysis.sweep_plots DIR``.

- ``convergence_<mode>.png``: the initial-state plane (x0_1, x0_2) of a mode; each x0
  is a square coloured by log10 y_tail_max when converged, a ring (same colours) when it
  did not converge and a black cross when it diverged. Where several runs share an x0
  (other parameters swept too), the worst status and the largest y_tail are shown.
- ``hist_y_tail.png``, ``hist_chattering.png``: histograms per mode of y_tail_max and of
  v_tail_tv (the chattering figure of metrics.md) over the runs that did not diverge.
- ``heatmap_<a>__<b>_<mode>.png``: the two first swept scalar parameters (columns
  besides x0 with more than one value): median log10 y_tail_max per cell, the converged
  share written in the cell.
"""

from __future__ import annotations

import csv
import math
import pathlib
import sys
from typing import Dict, List

import matplotlib

matplotlib.use('Agg')  # no display; must precede pyplot

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ['read_runs', 'write_figures']

_RANK = {'converged': 0, 'not_converged': 1, 'diverged': 2}
_FIXED = {'run', 'mode', 'status', 'diverged_t', 'x0_1', 'x0_2'}


def read_runs(path) -> List[Dict[str, str]]:
    """Rows of runs.csv as dicts of strings."""
    with open(path, newline='', encoding='utf-8') as fh:
        return list(csv.DictReader(fh))


def _f(s: str) -> float:
    try:
        return float(s)
    except (TypeError, ValueError):
        return math.nan


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def convergence_map(rows, mode: str, out: pathlib.Path, converged_y: float) -> pathlib.Path:
    cells: Dict[tuple, list] = {}
    for r in rows:
        key = (_f(r['x0_1']), _f(r['x0_2']))
        st, y = r['status'], _f(r['y_tail_max'])
        old = cells.get(key)
        if old is None:
            cells[key] = [st, y]
        else:
            if _RANK[st] > _RANK[old[0]]:
                old[0] = st
            if math.isfinite(y) and not (y <= old[1]):
                old[1] = y
    fig, ax = plt.subplots(figsize=(4.6, 3.8))
    pts = np.array(list(cells))
    st = np.array([v[0] for v in cells.values()])
    y = np.array([v[1] for v in cells.values()], dtype=float)
    ly = np.log10(np.where(y > 0, y, np.nan))
    vmin, vmax = -4.0, 1.0
    sc = None
    for status, marker, face in (('converged', 's', True), ('not_converged', 'o', False)):
        m = st == status
        if m.any():
            kw = dict(c=ly[m], cmap='viridis', vmin=vmin, vmax=vmax, marker=marker, s=46)
            if not face:
                kw = dict(facecolors='none', edgecolors=plt.cm.viridis(
                    np.clip((ly[m] - vmin) / (vmax - vmin), 0, 1)), marker=marker, s=46,
                    linewidths=1.6)
                ax.scatter(pts[m, 0], pts[m, 1], label='not converged', **kw)
            else:
                sc = ax.scatter(pts[m, 0], pts[m, 1], label='converged', **kw)
    m = st == 'diverged'
    if m.any():
        ax.scatter(pts[m, 0], pts[m, 1], c='k', marker='x', s=40, label='diverged')
    if sc is not None:
        fig.colorbar(sc, ax=ax, label='log10 y_tail_max')
    n = len(cells)
    nc = int(np.count_nonzero(st == 'converged'))
    ax.set_title(f'{mode}: {nc}/{n} x0 converged (y_tail <= {converged_y:g})', fontsize=9)
    ax.set_xlabel('x1(0)')
    ax.set_ylabel('x2(0)')
    ax.legend(fontsize=7, loc='upper center', bbox_to_anchor=(0.5, -0.14), ncol=3)
    fig.tight_layout()
    return _save(fig, out / f'convergence_{mode}.png')


def histogram(rows, key: str, title: str, out: pathlib.Path, name: str) -> pathlib.Path:
    fig, ax = plt.subplots(figsize=(4.6, 3.0))
    modes = list(dict.fromkeys(r['mode'] for r in rows))
    vals = {m: np.array([_f(r[key]) for r in rows if r['mode'] == m
                         and r['status'] != 'diverged'], dtype=float) for m in modes}
    allv = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in vals.values()] or [[]])
    if allv.size:
        bins = np.logspace(math.log10(allv.min()), math.log10(allv.max()) + 1e-9, 30)
        for m, v in vals.items():
            v = v[np.isfinite(v) & (v > 0)]
            if v.size:
                ax.hist(v, bins=bins, histtype='step', label=f'{m} ({v.size})', linewidth=1.4)
        ax.set_xscale('log')
        ax.legend(fontsize=7)
    ax.set_xlabel(key)
    ax.set_ylabel('runs')
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, out / name)


def swept_columns(rows) -> List[str]:
    """Parameter columns (not x0, not metrics) that take more than one numeric value."""
    if not rows:
        return []
    cols = list(rows[0])
    stop = cols.index('duration_s') if 'duration_s' in cols else len(cols)
    out = []
    for c in cols[:stop]:
        if c in _FIXED:
            continue
        vals = {r[c] for r in rows}
        if len(vals) > 1 and all(math.isfinite(_f(v)) for v in vals):
            out.append(c)
    return out


def heatmap(rows, a: str, b: str, mode: str, out: pathlib.Path,
            converged_y: float) -> pathlib.Path:
    rs = [r for r in rows if r['mode'] == mode]
    av = sorted({_f(r[a]) for r in rs})
    bv = sorted({_f(r[b]) for r in rs})
    med = np.full((len(bv), len(av)), np.nan)
    share = np.zeros_like(med)
    for i, y in enumerate(bv):
        for j, x in enumerate(av):
            cell = [r for r in rs if _f(r[a]) == x and _f(r[b]) == y]
            if not cell:
                continue
            yt = np.array([_f(r['y_tail_max']) for r in cell if r['status'] != 'diverged'])
            yt = yt[np.isfinite(yt) & (yt > 0)]
            if yt.size:
                med[i, j] = np.log10(np.median(yt))
            share[i, j] = sum(r['status'] == 'converged' for r in cell) / len(cell)
    fig, ax = plt.subplots(figsize=(4.8, 3.8))
    im = ax.imshow(med, origin='lower', cmap='viridis', aspect='auto')
    ax.set_xticks(range(len(av)), [f'{v:.3g}' for v in av], fontsize=7, rotation=45)
    ax.set_yticks(range(len(bv)), [f'{v:.3g}' for v in bv], fontsize=7)
    for i in range(len(bv)):
        for j in range(len(av)):
            ax.text(j, i, f'{share[i, j]:.0%}', ha='center', va='center', fontsize=6,
                    color='w')
    fig.colorbar(im, ax=ax, label='log10 median y_tail_max')
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.set_title(f'{mode}: converged share (y_tail <= {converged_y:g}) per cell', fontsize=9)
    fig.tight_layout()
    safe = f'{a}__{b}'.replace('/', '_')
    return _save(fig, out / f'heatmap_{safe}_{mode}.png')


def write_figures(out, converged_y: float = 0.01) -> List[pathlib.Path]:
    """Every figure of the module doc from ``out/runs.csv`` into ``out``."""
    out = pathlib.Path(out)
    rows = read_runs(out / 'runs.csv')
    paths = []
    modes = list(dict.fromkeys(r['mode'] for r in rows))
    for m in modes:
        paths.append(convergence_map([r for r in rows if r['mode'] == m], m, out,
                                     converged_y))
    paths.append(histogram(rows, 'y_tail_max', 'max |y| over the tail', out,
                           'hist_y_tail.png'))
    paths.append(histogram(rows, 'v_tail_tv', 'chattering: total variation of v (tail)',
                           out, 'hist_chattering.png'))
    sw = swept_columns(rows)
    if len(sw) >= 2:
        for m in modes:
            paths.append(heatmap(rows, sw[0], sw[1], m, out, converged_y))
    return paths


if __name__ == '__main__':
    for p in write_figures(sys.argv[1]):
        print(p)
