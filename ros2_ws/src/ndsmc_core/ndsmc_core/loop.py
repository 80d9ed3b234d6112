"""The offline closed loop: exactly the per-step calls of docs/design.md.

At step k (t_k = k * dt): the plant state x_k and the true g(t_k, x_k); the observer
``est_k = observer.step(t_k, x_k, v_prev)``; the controller
``out_k = controller.step(t_k, x_k, est_k)``; RK4 of the plant to t_{k+1} with v_k held.
The ROS nodes make the same calls with the values from the messages, so a lockstep graph
run reproduces :meth:`ClosedLoop.run` to rounding.
"""

from __future__ import annotations

from typing import Dict, List, Optional

import numpy as np

from . import topics
from .controllers import Controller, make_controller
from .observer import NeuralObserver
from .params import CommonParams, ControllerParams, ObserverParams, PlantParams
from .plant import DuffingHolmes

__all__ = ['ClosedLoop', 'COLUMNS', 'LTRO_COLUMNS', 'columns_for', 'build']

COLUMNS = ('t', 'x1', 'x2', 'x1hat', 'x2hat', 'g1', 'g2', 'g1hat', 'g2hat', 'g1hat_dot',
           'g2hat_dot', 'g1hat_ddot', 'g2hat_ddot', 'W11', 'W12', 'W13', 'W21', 'W22',
           'W23', 'u', 'udot', 'v', 's1', 's2', 'xd2', 'xd2_dot', 'xd2_ddot')
LTRO_COLUMNS = topics.INTERNALS_LTRO.fields[len(topics.INTERNALS.fields):]


def columns_for(mode: str) -> tuple:
    """samples.csv columns of a run in ``mode``."""
    return COLUMNS + (LTRO_COLUMNS if mode == 'dsmc_ltro' else ())


class ClosedLoop:
    """Plant, neural observer and controller stepped as in docs/design.md.

    Parameters
    ----------
    common : CommonParams
        dt of the run.
    plant : DuffingHolmes
        Its ``params.x0`` is the initial state.
    observer : NeuralObserver (or anything with ``reset`` and ``step(t, x, v_prev)``)
        Runs in every mode; in dsmc_ltro it is recorded but the controller ignores it.
    controller : Controller
    """

    def __init__(self, common: CommonParams, plant: DuffingHolmes, observer,
                 controller: Controller):
        self.common = common
        self.plant = plant
        self.observer = observer
        self.controller = controller

    @property
    def mode(self) -> str:
        return self.controller.mode

    def run(self, duration: Optional[float] = None) -> Dict[str, np.ndarray]:
        """Run N = round(duration / dt) steps from x0.

        Parameters
        ----------
        duration : float, optional
            Seconds; default the plant parameter ``duration``.

        Returns
        -------
        dict of str -> ndarray
            The columns of :func:`columns_for` (samples.csv), one row per step.

        Raises
        ------
        NonFiniteError
            From any component (the run is abandoned).
        """
        if duration is None:
            duration = self.plant.params.duration
        dt = self.common.dt
        n = int(round(duration / dt))
        ltro = self.mode == 'dsmc_ltro'
        self.observer.reset()
        self.controller.reset()
        plant, obs, ctrl = self.plant, self.observer, self.controller
        g_fn, step_fn = plant._g, plant.step_floats
        x1, x2 = (float(v) for v in plant.params.x0)
        v_prev = None
        rows: List[tuple] = []
        append = rows.append
        lfields = LTRO_COLUMNS
        for k in range(n):
            t = k * dt
            g1, g2 = g_fn(t, x1, x2)
            x = (x1, x2)
            est = obs.step(t, x, v_prev)
            out = ctrl.step(t, x, est)
            v = out.v
            it = out.internals
            xh, gh, ghd, ghdd = est.xhat, est.ghat, est.ghat_dot, est.ghat_ddot
            row = (t, x1, x2, xh[0], xh[1], g1, g2, gh[0], gh[1], ghd[0], ghd[1],
                   ghdd[0], ghdd[1], *est.W.reshape(-1), it['u'], it['udot'], v, it['s1'],
                   it['s2'], it['xd2'], it['xd2_dot'], it['xd2_ddot'])
            if ltro:
                row = row + tuple(it[f] for f in lfields)
            append(row)
            x1, x2 = step_fn(t, x1, x2, v, dt)
            v_prev = v
        cols = columns_for(self.mode)
        data = np.array(rows, dtype=float).reshape(n, len(cols))
        return {c: data[:, i].copy() for i, c in enumerate(cols)}


def build(common: CommonParams = CommonParams(), plant: PlantParams = PlantParams(),
          observer: ObserverParams = ObserverParams(),
          controller: ControllerParams = ControllerParams()) -> ClosedLoop:
    """Return a ClosedLoop: DuffingHolmes, NeuralObserver, the ``controller.mode`` law."""
    return ClosedLoop(common, DuffingHolmes(plant), NeuralObserver(observer, common),
                      make_controller(controller, common))
