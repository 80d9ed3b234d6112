"""Write config/*.yaml from the parameter specs (the dataclass defaults are the truth).

``python -m ndsmc_core.configgen [DIR]`` (default ``config``) rewrites
common.yaml, plant_sim.yaml, neural_observer.yaml and controller.yaml with the paper
defaults, units, equation numbers and rules as comments. tests/test_core_params.py
checks that the files in the repository load to exactly the defaults.
"""

from __future__ import annotations

import pathlib
import sys
import textwrap
from typing import Dict, List, Sequence

from . import params

HEADER = ('# ndsmc parameters (ROS 2 --params-file layout). Values are the paper defaults of\n'
          '# ndsmc_core.params (the single source of truth); units and equations in the\n'
          '# comments. Regenerate with `python -m ndsmc_core.configgen config`.\n')

INTRO = {
    params.COMMON_SECTION: 'Shared by every node (dt, state feedback v = -a1 x1 - a2 x2 + u).',
    'plant_sim': 'plant_sim: Duffing-Holmes plant (Eq. 78/79), its start gate, schedulers and '
                 'command gates (docs/nodes.md). QoS options (qos_depth, ...) are '
                 'documented in docs/nodes.md.',
    'neural_observer': 'neural_observer: the neural observer (Eq. 8-17).',
    'controller': 'controller: SMC (Eq. 31-39), DSMC (Eq. 45-55), DSMC with LTRO (Eq. 61-77).',
}

#: Extra comment lines per parameter: the reasons behind values the paper does not give.
NOTES: Dict[str, str] = {
    'eta': (
        'Chosen by measurement (ndsmc-sim, paper settings otherwise, 10 s, lyapunov law; '
        'y = y_tail_max, thresholds 0.01): eta 1.5-2.5 with rho 2-5 meets every '
        'threshold in smc and dsmc (y 0.0031-0.0063); eta = 3 fails dsmc for rho 2 '
        '(y 0.030) and 4 (y 0.011); eta >= 5 diverges for small rho (the 100 Hz '
        'adaptation loop). eta = 2, rho = 3 is the middle of the safe region: '
        'smc y 0.0050, dsmc y 0.0060, peak |v| 126 / 97.'),
    'rho': (
        'Chosen with eta (see there): rho = 0 drifts (dsmc fails for eta >= 2), '
        'rho >= 1 bounds W; 3 sits in the middle of the region where both loops pass.'),
}


#: Commented-out examples for parameters whose default (an empty list) is not written.
EXAMPLES: Dict[str, str] = {
    'schedule': "['5.0: mode=dsmc_ltro', '10.0: mode=smc', '12.0: h1=3.0']",
}


def _comment(text: str, indent: str) -> List[str]:
    return [indent + '# ' + line for line in textwrap.wrap(text, 84 - len(indent))]


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    if isinstance(value, str) and (not value or value.startswith('/')):
        return repr(value)   # '' and '/topic' must stay strings in YAML
    return str(value)


def render(section: str) -> str:
    """The YAML text of one node's file."""
    specs: Sequence[params.ParamSpec] = (
        params.COMMON_SPECS if section == params.COMMON_SECTION
        else [s for s in params.SPECS[section] if s not in params.COMMON_SPECS])
    lines = [HEADER.rstrip('\n')] + _comment(INTRO[section], '')
    lines += [f'{section}:', '  ros__parameters:']
    groups: Dict[str, List[params.ParamSpec]] = {}
    flat = []
    for s in specs:
        if '.' in s.name:
            groups.setdefault(s.name.split('.', 1)[0], []).append(s)
        else:
            flat.append(s)

    def emit(s: params.ParamSpec, key: str, indent: str):
        lines.extend(_comment(s.description, indent))
        if s.name in NOTES:
            lines.extend(_comment(NOTES[s.name], indent))
        lines.extend(_comment('rule: ' + s.rule, indent))
        if s.type.endswith('_array') and not s.default:
            # rcl's YAML parser refuses an empty list (it cannot type it): show an example.
            lines.append(f'{indent}# {key}: {EXAMPLES.get(s.name, "[]")}')
            return
        lines.append(f'{indent}{key}: {_yaml_value(s.default)}')

    for s in flat:
        emit(s, s.name, '    ')
    for group, members in groups.items():
        lines.append(f'    {group}:')
        for s in members:
            emit(s, s.name.split('.', 1)[1], '      ')
    return '\n'.join(lines) + '\n'


FILES = {
    params.COMMON_SECTION: 'common.yaml',
    'plant_sim': 'plant_sim.yaml',
    'neural_observer': 'neural_observer.yaml',
    'controller': 'controller.yaml',
}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = pathlib.Path(argv[0] if argv else 'config')
    out.mkdir(parents=True, exist_ok=True)
    for section, name in FILES.items():
        (out / name).write_text(render(section), encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
