"""Shared figure plumbing: the Agg backend, one look for every figure, headings.

Every figure is headed with the paper figure it corresponds to (``Fig. 7 (DSMC): ...``)
and names the run it was drawn from, so a PNG read on its own says what it shows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import matplotlib

matplotlib.use('Agg')  # no display; must precede pyplot

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ['plt', 'MODE_NAMES', 'new_figure', 'heading', 'save', 'tail_start',
           'time_axis', 'mark_tail', 'DPI']

DPI = 130
MODE_NAMES = {'smc': 'SMC', 'dsmc': 'DSMC', 'dsmc_ltro': 'DSMC-LTRO'}
#: Colours: measured/true signals, estimates, references, extra traces.
TRUE_C, EST_C, REF_C, ALT_C = '#1f77b4', '#d62728', '#2ca02c', '#9467bd'


def new_figure(rows: int = 1, cols: int = 1, *, height: float = 3.6, width: float = 8.0,
               sharex: bool = True, squeeze: bool = True):
    """Return a figure with ``rows`` x ``cols`` axes, sized for reading at 100 %."""
    fig, axes = plt.subplots(rows, cols, figsize=(width, 0.6 + height * rows),
                             sharex=sharex, squeeze=squeeze, constrained_layout=True)
    for ax in np.atleast_1d(axes).ravel():
        ax.grid(True, alpha=0.3)
    return fig, axes


def heading(fig, number: Optional[object], what: str, run_name: str,
            mode: Optional[str] = None, kind: str = 'Extra', runs: bool = False) -> str:
    """Set the figure's heading.

    Set the figure's heading: paper figure (or ``kind`` when the paper has none),
    mode, what it shows, the run (or runs).
    """
    if number is None:
        fig_part = kind
    elif isinstance(number, (list, tuple)):
        fig_part = 'Figs. ' + '-'.join(str(n) for n in (number[0], number[-1]))
    else:
        fig_part = f'Fig. {number}'
    mode_part = f' ({MODE_NAMES.get(mode, mode)})' if mode else ''
    title = f'{fig_part}{mode_part}: {what}'
    fig.suptitle(f'{title}\n{"runs" if runs else "run"} {run_name}', fontsize=11)
    return title


def time_axis(ax, label: str = 't [s]'):
    ax.set_xlabel(label)


def tail_start(t: np.ndarray) -> float:
    """Start of the tail (metrics.md: T/2 after the first sample)."""
    return float(t[0] + (t[-1] - t[0] + (t[1] - t[0] if t.size > 1 else 0.0)) / 2.0)


def mark_tail(ax, t: np.ndarray):
    """Shade the tail over which the tail metrics are taken."""
    ax.axvspan(tail_start(t), t[-1], color='0.85', alpha=0.35, lw=0, label='tail (metrics)')


def save(fig, path: Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def legend(ax, outside: bool = False, **kw):
    """Draw the legend inside or above the axes.

    Legend inside (``loc``) or, with ``outside``, in a row above the axes (figures
    with an inset, where no corner is free).
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    if outside:
        ax.legend(loc='lower left', bbox_to_anchor=(0.0, 1.0), ncol=min(len(handles), 3),
                  fontsize=8, frameon=False, borderaxespad=0.2)
    else:
        ax.legend(loc=kw.pop('loc', 'best'), fontsize=8, framealpha=0.85, **kw)


def _abs_max(y) -> float:
    """Largest finite |y|, 0 when ``y`` has no finite value (a column empty in an outage)."""
    y = np.abs(np.asarray(y, dtype=float))
    y = y[np.isfinite(y)]
    return float(y.max()) if y.size else 0.0


def symlog_for_tail(ax, t: np.ndarray, series: Sequence) -> None:
    """Use a symmetric log y-scale whose linear band holds the tail's values.

    Symmetric log y-scale whose linear band holds the tail's values, so a large
    transient and a small steady state are both readable.
    """
    sel = t >= tail_start(t)
    level = max((_abs_max(np.asarray(y)[sel]) for y in series), default=0.0)
    peak = max((_abs_max(y) for y in series), default=0.0)
    if level > 0 and peak > 30 * level:
        ax.set_yscale('symlog', linthresh=level)
        ax.text(0.005, 0.985, f'symlog scale, linear for |y| < {level:.3g}',
                transform=ax.transAxes, fontsize=7, va='top', color='0.35')


def inset_zoom(ax, t: np.ndarray, series: Sequence, t0: float, *, label: str = 'tail'):
    """Return an inset showing the tail of ``series`` ((y, style kwargs) pairs) magnified.

    Missing values (NaN: a step topic absent in an outage) are left out of the limits;
    no inset when the tail has no finite value.
    """
    sel = t >= t0
    if sel.sum() < 2:
        return None
    tails = [(np.asarray(y, dtype=float)[sel], kw) for y, kw in series]
    finite = np.concatenate([y[np.isfinite(y)] for y, _ in tails])
    if finite.size == 0:
        return None
    lo, hi = float(finite.min()), float(finite.max())
    ins = ax.inset_axes([0.58, 0.5, 0.4, 0.42])
    for y, kw in tails:
        ins.plot(t[sel], y, **kw)
    pad = 0.1 * (hi - lo) if hi > lo else (abs(hi) * 0.1 + 1e-6)
    ins.set_ylim(lo - pad, hi + pad)
    ins.set_title(f'{label} (zoom)', fontsize=7)
    ins.tick_params(labelsize=7)
    ins.grid(True, alpha=0.3)
    return ins


def shade_spans(fig, spans) -> None:
    """Shade gaps and outages (``outages.spans``) on every time axis of ``fig``.

    An outage (a node died) is red, a gap in the stamps orange; each kind is labelled
    once per axis, so the legend says what the shading is.
    """
    colours = {'outage': ('tab:red', 0.18), 'gap': ('tab:orange', 0.22)}
    for ax in fig.axes:
        if ax.get_xlabel() != 't [s]':
            continue
        seen = set()
        for sp in spans:
            colour, alpha = colours.get(sp['kind'], ('0.5', 0.2))
            label = None
            if sp['kind'] not in seen:
                label = 'node outage' if sp['kind'] == 'outage' else 'gap in the stamps'
                seen.add(sp['kind'])
            t1 = max(sp['t_to'], sp['t_from'] + 1e-3)
            ax.axvspan(sp['t_from'], t1, color=colour, alpha=alpha, lw=0, label=label)
        if seen:
            legend(ax)
