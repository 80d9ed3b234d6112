"""The paper-figure map: which function draws which figure of the paper.

One module per figure group (``plant``, ``states``, ``sliding``, ``inputs``,
``estimation``, ``timing``, ``compare``); this registry is the one place that says which paper
figure each function reproduces. Figs. 6-22 come in one figure per controller mode, so
a run of mode m gets the figure number of m. Every function takes
``(run, number, metrics)`` and returns a matplotlib Figure, or None when the run lacks
the signals (e.g. u' in smc mode).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

from ndsmc_core.params import MODES

from . import estimation, inputs, plant, sliding, states, timing

__all__ = ['FigureSpec', 'FIGURES', 'PAPER_FIGURE_MAP', 'figures_for']


@dataclass(frozen=True)
class FigureSpec:
    """One figure group.

    Attributes
    ----------
    key : str
        Short name, part of the file name.
    numbers : dict or int or None
        Paper figure number per mode (dict), one number for every mode (int), or None
        for a figure the paper does not have (an extra).
    what : str
        What it shows (report caption).
    draw : callable
        ``draw(run, number, metrics) -> Figure or None``.
    modes : tuple of str, optional
        The modes it applies to (default: those of ``numbers``, or every mode).
    """

    key: str
    numbers: object
    what: str
    draw: Callable
    modes: Optional[Tuple[str, ...]] = None

    def number(self, mode: str) -> Optional[int]:
        if isinstance(self.numbers, dict):
            return self.numbers.get(mode)
        return self.numbers

    def applies(self, mode: str) -> bool:
        if self.modes is not None:
            return mode in self.modes
        return not isinstance(self.numbers, dict) or mode in self.numbers

    def filename(self, mode: str) -> str:
        n = self.number(mode)
        return f'fig{n:02d}_{self.key}.png' if n is not None else f'extra_{self.key}.png'


def _per_mode(*numbers):
    if len(numbers) == 3:
        return dict(zip(MODES, numbers))
    return dict(zip(MODES[1:], numbers))  # u': no SMC figure (SMC has no u' law)


FIGURES: Tuple[FigureSpec, ...] = (
    FigureSpec('phase_portrait', 2, 'plant phase portrait (x1, x2)', plant.phase_portrait),
    FigureSpec('uncertainty', 3, 'uncertainties g1, g2 and estimates', plant.uncertainties),
    FigureSpec('uncertainty_dot', 4, "first derivatives g1', g2' and estimates",
               plant.uncertainty_first_derivatives),
    FigureSpec('uncertainty_ddot', 5, "second derivatives g1'', g2'' and estimates",
               plant.uncertainty_second_derivatives),
    FigureSpec('output_y', _per_mode(6, 7, 8), 'output y = x1 and its estimate',
               states.output_y),
    FigureSpec('state_x2', _per_mode(9, 10, 11), 'state x2 and its estimate', states.state_x2),
    FigureSpec('s1', _per_mode(12, 13, 14), 'sliding variable s1', sliding.s1),
    FigureSpec('s2', _per_mode(15, 16, 17), 'sliding variable s2', sliding.s2),
    FigureSpec('input_v', _per_mode(18, 19, 20), 'input signal v', inputs.input_v),
    FigureSpec('udot', _per_mode(21, 22), "u' (DSMC law output)", inputs.udot),
    FigureSpec('observer_error', None, 'neural observer estimation errors',
               estimation.observer_errors),
    FigureSpec('ltro_error', None, 'LTRO estimation errors', estimation.ltro_errors,
               modes=('dsmc_ltro',)),
    FigureSpec('fft_v', None, 'amplitude spectrum of v over the tail', inputs.fft_v),
    FigureSpec('loop_latency', None, 'loop latency per step', timing.loop_latency),
)

#: Paper figure number -> (mode or None for every mode, drawing function).
PAPER_FIGURE_MAP: Dict[int, Tuple[Optional[str], Callable]] = {}
for _spec in FIGURES:
    if isinstance(_spec.numbers, dict):
        for _mode, _n in _spec.numbers.items():
            PAPER_FIGURE_MAP[_n] = (_mode, _spec.draw)
    elif _spec.numbers is not None:
        PAPER_FIGURE_MAP[_spec.numbers] = (None, _spec.draw)
del _spec


def figures_for(mode: str) -> List[FigureSpec]:
    """Return the figure groups that apply to a run of ``mode``, in report order."""
    return [spec for spec in FIGURES if spec.applies(mode)]
