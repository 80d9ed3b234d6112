"""Figs. 2-5: phase portrait, uncertainties and their derivatives.

Figs. 2-5: the plant's phase portrait and the uncertainties g1, g2 with their first
and second time derivatives, true (simulator: /plant/uncertainty, derivatives by
central differences of the recorded g) against the neural observer's ghat, ghat',
ghat'' (/observer/estimate).
"""

from __future__ import annotations

import numpy as np

from .common import ALT_C, EST_C, heading, legend, new_figure, REF_C, symlog_for_tail, TRUE_C

__all__ = ['phase_portrait', 'uncertainties', 'uncertainty_first_derivatives',
           'uncertainty_second_derivatives', 'true_derivative']


def true_derivative(t: np.ndarray, y: np.ndarray, order: int) -> np.ndarray:
    """d^order y / dt^order by second-order central differences on the stamps."""
    for _ in range(order):
        y = np.gradient(y, t)
    return y


def recorded_plant_params(run):
    """Return the run's PlantParams.

    The run's PlantParams from its recorded parameter files (``custom_data``
    ``params:<path>``, the recorder's convention), else the paper defaults.

    Returns
    -------
    (PlantParams, str)
        The parameters and where they came from.
    """
    from ndsmc_bag.bagread import recorded_params
    from ndsmc_core import params

    if not any(k.startswith('params:') for k in run.custom_data):
        return params.PlantParams(), 'paper defaults (the bag records no parameter files)'
    try:
        values = recorded_params(run.custom_data, 'plant_sim')
        return params.plant_params(values, 'recorded parameter files', strict=False), \
            'the recorded parameter files'
    except params.ParameterError as err:
        return params.PlantParams(), f'paper defaults (recorded files unreadable: {err})'


def open_loop(plant_params, x0, duration: float, dt: float):
    """Return the plant alone (v = 0) from x0: RK4 with ndsmc_core.plant, as plant_sim steps."""
    from dataclasses import replace

    from ndsmc_core import plant as core_plant

    model = core_plant.PlantModel(replace(plant_params, x0=tuple(float(v) for v in x0)))
    n = int(round(duration / dt))
    xs = np.empty((n + 1, 2))
    x1, x2 = float(x0[0]), float(x0[1])
    xs[0] = x1, x2
    for k in range(n):
        x1, x2 = model.step_floats(k * dt, x1, x2, 0.0, dt)
        if not (np.isfinite(x1) and np.isfinite(x2)):
            return xs[:k + 1]
        xs[k + 1] = x1, x2
    return xs


#: Length of the open-loop reference trajectory of Fig. 2 [s].
OPEN_LOOP_S = 60.0


def phase_portrait(run, number, metrics=None):
    """Fig. 2: the phase portrait x2 against x1.

    Fig. 2: x2 against x1 over the run (closed loop, start and end marked) and, for a
    simulator run, the plant alone (v = 0) from the same x(0), simulated with
    ndsmc_core.plant and the run's recorded plant parameters.
    """
    s = run.record
    sim = run.has_truth
    fig, axes = new_figure(1, 2 if sim else 1, height=5.0, width=11.0 if sim else 6.4,
                           sharex=False, squeeze=False)
    ax = axes[0, 0]
    ax.plot(s['x1'], s['x2'], color=TRUE_C, lw=1.0, label='(x1, x2), measured')
    ax.plot(s['x1'][0], s['x2'][0], 'o', color=REF_C, label=f't = {s["t"][0]:g} s (start)')
    ax.plot(s['x1'][-1], s['x2'][-1], 's', color=EST_C, label=f't = {s["t"][-1]:g} s (end)')
    if 'x1hat' in s:
        ax.plot(s['x1hat'], s['x2hat'], color=ALT_C, lw=0.7, ls='--', alpha=0.8,
                label='(x1hat, x2hat), neural observer')
    ax.set_xlabel('x1 = y [-]')
    ax.set_ylabel('x2 [-]')
    ax.set_title('closed loop (this run)', fontsize=9, loc='left')
    legend(ax)
    if sim:
        pp, source = recorded_plant_params(run)
        xs = open_loop(pp, (s['x1'][0], s['x2'][0]), OPEN_LOOP_S, run.dt)
        ax = axes[0, 1]
        ax.plot(xs[:, 0], xs[:, 1], color='0.3', lw=0.6, label=f'(x1, x2), v = 0, '
                f'{(len(xs) - 1) * run.dt:g} s')
        ax.plot(xs[0, 0], xs[0, 1], 'o', color=REF_C, label='x(0) of the run')
        ax.set_xlabel('x1 [-]')
        ax.set_ylabel('x2 [-]')
        ax.set_title(f'plant alone (v = 0), {pp.model} model', fontsize=9, loc='left')
        ax.text(0.01, 0.01, f'simulated with ndsmc_core.plant (RK4, dt = {run.dt:g} s), '
                f'not recorded\nparameters: {source}', transform=ax.transAxes, fontsize=7,
                color='0.35', va='bottom')
        legend(ax, loc='upper right')
    heading(fig, number, 'phase portrait of the plant', run.name, run.mode)
    return fig


def _g_figure(run, number, order: int, what: str):
    s = run.record
    has_true = 'g1' in s
    suffix = {0: 'hat', 1: 'hat_dot', 2: 'hat_ddot'}[order]
    has_est = f'g1{suffix}' in s
    if not (has_true or has_est):
        return None
    prime = "'" * order
    fig, axes = new_figure(2, 1, height=2.6)
    for i, ax in enumerate(axes, start=1):
        shown = []
        if has_true:
            g = true_derivative(s['t'], s[f'g{i}'], order)
            how = '' if order == 0 else ' (differences of recorded g)'
            ax.plot(s['t'], g, color=TRUE_C, lw=1.0, label=f'g{i}{prime} true{how}')
            shown.append(g)
        if has_est:
            ax.plot(s['t'], s[f'g{i}{suffix}'], color=EST_C, lw=1.0, ls='--',
                    label=f'g{i}hat{prime} neural observer')
            shown.append(s[f'g{i}{suffix}'])
        if order > 0:
            symlog_for_tail(ax, s['t'], shown)
        ax.set_ylabel(f'g{i} [-]' if order == 0 else
                      f'g{i}{prime} [1/s]' if order == 1 else f'g{i}{prime} [1/s^2]')
        kind = 'mismatched' if i == 1 else 'matched'
        ax.set_title(f'g{i} ({kind})', fontsize=9, loc='left')
        if not has_true:
            ax.text(0.99, 0.03, 'true g not recorded (no /plant/uncertainty)',
                    transform=ax.transAxes, ha='right', va='bottom', fontsize=8, color='0.3')
        legend(ax, loc='upper right')
    axes[-1].set_xlabel('t [s]')
    heading(fig, number, what, run.name, run.mode)
    return fig


def uncertainties(run, number, metrics=None):
    """Fig. 3: g1, g2 and their estimates."""
    return _g_figure(run, number, 0, 'uncertainties g1, g2 and their estimates')


def uncertainty_first_derivatives(run, number, metrics=None):
    """Fig. 4: g1', g2' and the observer's ghat'."""
    return _g_figure(run, number, 1, "first derivatives of the uncertainties g1', g2'")


def uncertainty_second_derivatives(run, number, metrics=None):
    """Fig. 5: g1'', g2'' and the observer's ghat''."""
    return _g_figure(run, number, 2, "second derivatives of the uncertainties g1'', g2''")
