"""The offline closed loop: exactly the per-step calls of docs/design.md.

At step k (t_k = k * dt): the plant state x_k and the true g(t_k, x_k); the observer
``est_k = observer.step(t_k, x_k, v_prev)``; the controller
``out_k = controller.step(t_k, x_k, est_k)``; RK4 of the plant to t_{k+1} with v_k held.
The ROS nodes make the same calls with the values from the messages, so a lockstep graph
run reproduces :meth:`ClosedLoop.run` to rounding.

A schedule (``common.schedule``, :mod:`ndsmc_core.schedule`) is applied at the first step
whose stamp reaches each entry's time, before that step's observer and controller
calls: observer changes by ``observer.retune``, controller changes (gains, ``mode``)
through :class:`controllers.SwitchingController`, which applies them at the start of
its step (a mode switch bumplessly). :attr:`ClosedLoop.events` lists what was applied.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional

import numpy as np

from . import params as _params
from . import schedule as _schedule
from . import topics
from .controllers import SwitchingController
from .observer import NeuralObserver
from .params import CommonParams, ControllerParams, ObserverParams, PlantParams
from .plant import PlantModel

__all__ = ['ClosedLoop', 'COLUMNS', 'LTRO_COLUMNS', 'columns_for', 'build', 'apply_due',
           'SCHEDULE_SOURCE']

#: How the ``source`` of every change the schedule queues begins (:func:`apply_due`).
SCHEDULE_SOURCE = "parameter 'schedule'"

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
        dt of the run, and its ``schedule`` unless ``schedule`` is given.
    plant : PlantModel
        Its ``params.x0`` is the initial state.
    observer : NeuralObserver (or anything with ``reset`` and ``step(t, x, v_prev)``)
        Runs in every mode; in dsmc_ltro it is recorded but the controller ignores it.
    controller : Controller or SwitchingController
        A plain law is wrapped in a SwitchingController (same results step for step).
    schedule : schedule.Schedule, optional
        Timed changes; default the one of ``common.schedule`` (validated against the
        observer's and controller's parameters).

    Raises
    ------
    params.ParameterError
        A bad schedule.
    """

    def __init__(self, common: CommonParams, plant: PlantModel, observer,
                 controller, schedule: Optional[_schedule.Schedule] = None):
        self.common = common
        self.plant = plant
        self.observer = observer
        if not isinstance(controller, SwitchingController):
            controller = SwitchingController.wrap(controller)
        self.controller = controller
        if schedule is None:
            schedule = _schedule.Schedule(common.schedule, '<schedule>', common,
                                          getattr(observer, 'params', None),
                                          controller.initial_params)
        self.schedule = schedule
        self.initial_mode = controller.initial_params.mode
        #: What the last :meth:`run` applied: one dict per change, in step order.
        self.events: List[Dict[str, Any]] = []

    @property
    def mode(self) -> str:
        """Return the controller mode the run starts in."""
        return self.initial_mode

    def modes(self) -> tuple:
        """Every mode of the run (the initial one, then the scheduled ones)."""
        return (self.initial_mode,) + self.schedule.modes()

    def columns(self) -> tuple:
        """samples.csv columns: the LTRO ones if any segment runs dsmc_ltro (NaN elsewhere)."""
        return columns_for('dsmc_ltro' if 'dsmc_ltro' in self.modes() else self.initial_mode)

    def _apply(self, due, t: float) -> None:
        apply_due(due, {'controller': self.controller, 'neural_observer': self.observer})

    def run(self, duration: Optional[float] = None) -> Dict[str, np.ndarray]:
        """Run N = round(duration / dt) steps from x0.

        Parameters
        ----------
        duration : float, optional
            Seconds; default the plant parameter ``duration``.

        Returns
        -------
        dict of str -> ndarray
            The columns of :meth:`columns` (samples.csv), one row per step.

        Raises
        ------
        NonFiniteError
            From any component (the run is abandoned).
        """
        if duration is None:
            duration = self.plant.params.duration
        dt = self.common.dt
        n = int(round(duration / dt))
        cols = self.columns()
        ltro_cols = len(cols) > len(COLUMNS)
        if hasattr(self.observer, 'restore_initial'):
            self.observer.restore_initial()
        self.observer.reset()
        self.controller.reset()
        self.events = []
        cursor = self.schedule.cursor() if self.schedule else None
        plant, obs, ctrl = self.plant, self.observer, self.controller
        g_fn, step_fn = plant._g, plant.step_floats
        x1, x2 = (float(v) for v in plant.params.x0)
        v_prev = None
        rows: List[tuple] = []
        append = rows.append
        lfields = LTRO_COLUMNS
        nan_ltro = (float('nan'),) * len(lfields)
        for k in range(n):
            t = k * dt
            if cursor is not None:
                due = cursor.due(t)
                if due:
                    n_ev = (len(ctrl.events), len(getattr(obs, 'events', ())))
                    self._apply(due, t)
            g1, g2 = g_fn(t, x1, x2)
            x = (x1, x2)
            est = obs.step(t, x, v_prev)
            out = ctrl.step(t, x, est)
            if cursor is not None and due:
                for ev in list(obs.events[n_ev[1]:]) + list(ctrl.events[n_ev[0]:]):
                    self.events.append(dict(ev, step=k))
            v = out.v
            it = out.internals
            xh, gh, ghd, ghdd = est.xhat, est.ghat, est.ghat_dot, est.ghat_ddot
            row = (t, x1, x2, xh[0], xh[1], g1, g2, gh[0], gh[1], ghd[0], ghd[1],
                   ghdd[0], ghdd[1], *est.W.reshape(-1), it['u'], it['udot'], v, it['s1'],
                   it['s2'], it['xd2'], it['xd2_dot'], it['xd2_ddot'])
            if ltro_cols:
                row = row + (tuple(it[f] for f in lfields) if out.mode == 'dsmc_ltro'
                             else nan_ltro)
            append(row)
            x1, x2 = step_fn(t, x1, x2, v, dt)
            v_prev = v
        data = np.array(rows, dtype=float).reshape(n, len(cols))
        return {c: data[:, i].copy() for i, c in enumerate(cols)}


def apply_due(due, targets) -> None:
    """Queue the schedule changes ``due`` at a step on their targets.

    ``targets``: node name -> object with ``change(changes, source, at)`` (the
    SwitchingController, the NeuralObserver). The graph nodes call this with their own
    component, ClosedLoop with both, so that the schedule acts identically.

    Raises
    ------
    params.ParameterError
        A target cannot take a change (e.g. an observer without ``change``).
    """
    for node in ('neural_observer', 'controller'):
        mine = [c for c in due if c.node == node]
        if not mine or node not in targets:
            continue
        target = targets[node]
        source = SCHEDULE_SOURCE + ' ' + '; '.join(repr(c.text) for c in mine)
        if not hasattr(target, 'change'):
            raise _params.ParameterError(
                f'{source}: the {node} {type(target).__name__} cannot change live')
        target.change(_schedule.merged(mine), source, at=max(c.t for c in mine))


def build(common: CommonParams = CommonParams(), plant: PlantParams = PlantParams(),
          observer: ObserverParams = ObserverParams(),
          controller: ControllerParams = ControllerParams()) -> ClosedLoop:
    """Return a ClosedLoop: PlantModel, NeuralObserver, a SwitchingController.

    The SwitchingController starts in ``controller.mode``; the schedule is
    ``common.schedule``.
    """
    return ClosedLoop(common, PlantModel(plant), NeuralObserver(observer, common),
                      SwitchingController(controller, common))
