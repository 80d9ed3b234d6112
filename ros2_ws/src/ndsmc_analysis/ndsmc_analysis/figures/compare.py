"""Comparison of several runs: overlays on aligned time, chattering bars.

Comparison of several runs: overlays on aligned time (t - t[0] of each run, so runs
that started at different stamps share one axis) and the chattering bar chart.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .common import heading, legend, MODE_NAMES, new_figure, plt

__all__ = ['OVERLAYS', 'overlay', 'tv_bars', 'run_label']

_COLOURS = plt.rcParams['axes.prop_cycle'].by_key()['color']

#: (key, signal, what, y label): one overlay figure each, paper figures named.
OVERLAYS = (
    ('y', 'x1', 'output y = x1 (Figs. 6-8)', 'y = x1 [-]'),
    ('x2', 'x2', 'state x2 (Figs. 9-11)', 'x2 [-]'),
    ('s1', 's1', 'sliding variable s1 (Figs. 12-14)', 's1 [-]'),
    ('s2', 's2', 'sliding variable s2 (Figs. 15-17)', 's2 [-]'),
    ('v', 'v', 'input signal v (Figs. 18-20)', 'v [-]'),
    ('udot', 'udot', "u' (Figs. 21-22)", "u' [1/s]"),
)


def run_label(run) -> str:
    return f'{run.name} ({MODE_NAMES.get(run.mode, run.mode)})'


def overlay(runs: Sequence, signal: str, what: str, ylabel: str, title_name: str):
    """One signal of every run over aligned time, full run and tail (zoomed)."""
    have = [r for r in runs if signal in r.record]
    if signal == 'udot':
        have = [r for r in have if r.mode != 'smc']
    if not have:
        return None
    fig, axes = new_figure(2, 1, height=3.0, sharex=False)
    for i, r in enumerate(have):
        t = r.record['t'] - r.record['t'][0]
        kw = {'color': _COLOURS[i % len(_COLOURS)], 'lw': 0.9, 'label': run_label(r)}
        axes[0].plot(t, r.record[signal], **kw)
        sel = t >= 0.5 * (t[-1] + (t[1] - t[0]))
        axes[1].plot(t[sel], r.record[signal][sel], **kw)
    axes[0].set_ylabel(ylabel)
    axes[0].set_title('whole run', fontsize=9, loc='left')
    axes[1].set_ylabel(ylabel)
    axes[1].set_title('tail (second half of each run)', fontsize=9, loc='left')
    for ax in axes:
        ax.set_xlabel('t - t0 [s] (aligned)')
        ax.axhline(0.0, color='k', lw=0.5)
    legend(axes[0], loc='upper right')
    heading(fig, None, what, title_name, kind='Comparison', runs=True)
    return fig


def tv_bars(runs: Sequence, metrics: Sequence[dict], title_name: str):
    """Tail total variation of v per run (chattering index), log scale."""
    vals = [m.get('v_tail_tv') for m in metrics]
    if all(v is None for v in vals):
        return None
    fig, ax = new_figure(1, 1, height=3.4, width=7.0, sharex=False)
    labels = [run_label(r) for r in runs]
    heights = [v if v is not None else np.nan for v in vals]
    colours = [_COLOURS[i % len(_COLOURS)] for i in range(len(runs))]
    bars = ax.bar(range(len(runs)), heights, color=colours)
    for b, v in zip(bars, vals):
        if v is not None:
            ax.annotate(f'{v:.3g}', (b.get_x() + b.get_width() / 2, b.get_height()),
                        ha='center', va='bottom', fontsize=8)
    ax.set_xticks(range(len(runs)), labels, rotation=15, ha='right', fontsize=8)
    ax.set_yscale('log')
    ax.set_ylabel('v_tail_tv [-] (log)')
    heading(fig, None, 'chattering, total variation of v over the tail', title_name,
            kind='Comparison', runs=True)
    return fig
