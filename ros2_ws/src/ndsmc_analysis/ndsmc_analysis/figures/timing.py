"""Extra: the loop latency of every step, from the timing of the run.

The latency of step k is the time from the publication of its state to the arrival of
its own command at the plant (``ndsmc_core.metrics.loop_latency_ms``); a command that
had not arrived when the next state was published is a deadline miss, and a step whose
own command never reached the plant (it held another, or none) has no latency.
"""

from __future__ import annotations

import numpy as np

from .common import ALT_C, heading, legend, new_figure, TRUE_C

__all__ = ['loop_latency']


def loop_latency(run, number, metrics=None):
    """Extra: latency per step [ms] against t, the period dt, the steps without a command.

    None for a run without timing (nor receive times to rebuild it from).
    """
    lat = run.latency_ms
    if lat is None or not np.isfinite(lat).any():
        return None
    t = run.record['t']
    fig, ax = new_figure(1, 1, height=3.8)
    ok = np.isfinite(lat)
    ax.plot(t[ok], lat[ok], '.', color=TRUE_C, ms=2.0, label='state published -> command in')
    ax.axhline(run.dt * 1e3, color='0.4', lw=0.8, ls='--',
               label=f'period dt = {run.dt * 1e3:g} ms')
    none = ~ok
    if none.any():
        ax.plot(t[none], np.zeros(int(none.sum())), '|', color=ALT_C, ms=6,
                label=f'{int(none.sum())} step(s) without their own command')
    m = metrics or {}
    parts = [f'{k[len("loop_latency_ms_"):]} {m[k]:.3g} ms'
             for k in ('loop_latency_ms_p50', 'loop_latency_ms_p99', 'loop_latency_ms_max')
             if m.get(k) is not None]
    if m.get('deadline_misses') is not None:
        parts.append(f'deadline misses {m["deadline_misses"]}')
    if parts:
        ax.text(0.01, 0.97, ', '.join(parts), transform=ax.transAxes, fontsize=8,
                va='top')
    ax.set_ylabel('latency [ms]')
    ax.set_xlabel('t [s]')
    ax.set_ylim(0.0, 1.2 * max(run.dt * 1e3, float(np.nanmax(lat))))   # room for the text
    legend(ax, outside=True)
    heading(fig, number, f'loop latency per step (timing from {run.timing_source})',
            run.name, run.mode)
    return fig
