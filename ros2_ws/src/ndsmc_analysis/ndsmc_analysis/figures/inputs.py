"""Figs. 18-22: the plant input v, u', and the spectrum of v.

Figs. 18-20 (the plant input v), 21-22 (u', the DSMC laws' output, Eq. 55 / 77),
and the amplitude spectrum of v over the tail (chattering in the frequency domain).
"""

from __future__ import annotations

import numpy as np

from .common import (EST_C, heading, inset_zoom, legend, mark_tail, new_figure, REF_C,
                     tail_start, TRUE_C)

__all__ = ['input_v', 'udot', 'fft_v', 'amplitude_spectrum', 'missing_command',
           'HF_CUTOFF_HZ']

#: Cutoff of the high-frequency share annotated on the spectrum (below Nyquist at 100 Hz).
HF_CUTOFF_HZ = 10.0


def input_v(run, number, metrics=None):
    """Figs. 18-20: v = -a1 x1 - a2 x2 + u, the plant input.

    Where a state has no command of its stamp (the controller was down, a message lost)
    the curve of v breaks; the command the plant applied there instead (held, or 0),
    known from /plant/timing, is drawn as points of its own.
    """
    s = run.record
    t = s['t']
    fig, ax = new_figure(1, 1, height=3.8)
    mark_tail(ax, t)
    ax.plot(t, s['v'], color=TRUE_C, lw=0.8, label='v (plant input)')
    held = missing_command(run)
    if held is not None and held.any():
        ax.plot(t[held], run.v_applied[held], '.', color=REF_C, ms=2.5,
                label='v applied with no command of that stamp (held, or 0)')
    if 'u' in s:
        ax.plot(t, s['u'], color=EST_C, lw=0.8, ls='--', alpha=0.8, label='u')
    tv = (metrics or {}).get('v_tail_tv')
    if tv is not None:
        ax.text(0.01, 0.03, f'tail total variation of v: {tv:.3g}', transform=ax.transAxes,
                fontsize=8, va='bottom')
    ax.set_ylabel('v, u [-]')
    ax.set_xlabel('t [s]')
    legend(ax, outside=True)
    inset_zoom(ax, t, [(s['v'], {'color': TRUE_C, 'lw': 0.8})], tail_start(t))
    heading(fig, number, 'input signal v', run.name, run.mode)
    return fig


def udot(run, number, metrics=None):
    """Figs. 21-22: u', the output of the DSMC laws, integrated to u."""
    s = run.record
    if 'udot' not in s:
        return None
    t = s['t']
    fig, ax = new_figure(1, 1, height=3.8)
    mark_tail(ax, t)
    ax.plot(t, s['udot'], color=TRUE_C, lw=0.6, label="u' (law output)")
    ax.set_ylabel("u' [1/s]")
    ax.set_xlabel('t [s]')
    legend(ax, outside=True)
    inset_zoom(ax, t, [(s['udot'], {'color': TRUE_C, 'lw': 0.6})], tail_start(t))
    heading(fig, number, "derivative u' of the control signal", run.name, run.mode)
    return fig


def missing_command(run):
    """Mask over ``run.record``: no command of the state's stamp, but the applied v known.

    None for a bag without /plant/timing (what the plant applied is unknown there).
    """
    if run.v_applied is None:
        return None
    return ~np.isfinite(run.record['v']) & np.isfinite(run.v_applied)


def amplitude_spectrum(t: np.ndarray, y: np.ndarray):
    """One-sided amplitude spectrum of y (mean removed, Hann window, amplitude-corrected).

    Returns
    -------
    f : ndarray
        Frequencies [Hz].
    amp : ndarray
        Amplitude per frequency bin, in the unit of y.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    dt = float(np.median(np.diff(t)))
    win = np.hanning(n)
    spec = np.fft.rfft((y - y.mean()) * win)
    amp = 2.0 * np.abs(spec) / win.sum()
    return np.fft.rfftfreq(n, dt), amp


def fft_v(run, number, metrics=None):
    """Extra: amplitude spectrum of v over the tail, log scale (the complete steps)."""
    s = run.signals
    t = s['t']
    sel = t >= tail_start(t)
    if sel.sum() < 8:
        return None
    f, amp = amplitude_spectrum(t[sel], s['v'][sel])
    fig, ax = new_figure(1, 1, height=3.8)
    ax.semilogy(f[1:], np.maximum(amp[1:], 1e-12), color=TRUE_C, lw=0.8, label='|V(f)|, tail')
    power = amp[1:] ** 2
    hf = float(power[f[1:] >= HF_CUTOFF_HZ].sum() / power.sum()) if power.sum() > 0 else 0.0
    ax.axvline(HF_CUTOFF_HZ, color='0.4', lw=0.8, ls='--',
               label=f'{HF_CUTOFF_HZ:g} Hz: {100 * hf:.1f} % of the power above')
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('amplitude of v [-]')
    ax.set_xlim(0, f[-1])
    legend(ax, loc='upper right')
    heading(fig, number, f'amplitude spectrum of v over the tail (t >= {t[sel][0]:g} s)',
            run.name, run.mode)
    return fig
