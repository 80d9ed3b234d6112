"""Write config/*.yaml from the parameter specs (the dataclass defaults are the truth).

``python -m ndsmc_core.configgen [DIR]`` (default ``config``) rewrites
common.yaml, plant_sim.yaml, neural_observer.yaml and controller.yaml with the
defaults, units, equation numbers and rules as comments, and variants/paper.yaml with
the paper's values where the defaults differ (``params.paper_overlay``);
``python -m ndsmc_core.configgen --docs docs/nodes.md`` rewrites the parameter table
there (every parameter: live or read-only with the reason, range, rule). tests/test_core_params.py
checks that the files in the repository load to exactly the defaults.
"""

from __future__ import annotations

import pathlib
import sys
import textwrap
from typing import Dict, List, Sequence

from . import params

HEADER = ('# ndsmc parameters (ROS 2 --params-file layout). Values are the defaults of\n'
          "# ndsmc_core.params (the single source of truth): the paper's, except the\n"
          '# observer design that config/variants/paper.yaml sets back; units and\n'
          '# equations in the comments. Regenerate with\n'
          '# `python -m ndsmc_core.configgen config`.\n')
PAPER_FILE = 'variants/paper.yaml'
PAPER_HEADER = (
    "# The paper's exact configuration, as an overlay on config/*.yaml: the values where\n"
    "# the project's defaults differ from the paper's (docs/method.md, 'The default\n"
    "# observer'). The paper's figures, thresholds and the reference bags come from\n"
    '#   ndsmc-sim --params config/*.yaml config/variants/paper.yaml ...\n'
    '#   scripts/run_loop.sh --params config/variants/paper.yaml ...\n'
    '# Generated from ndsmc_core.params (`python -m ndsmc_core.configgen config`).\n')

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
        'The default design (docs/method.md, "The default observer"): start = measured, '
        'eta = 10, rho = 10 converges from every x0 of [-2.5, 2.5]^2 on both plant models '
        'tighter than DSMC-LTRO and, with no_echo_latency_s, under every command latency '
        "band of docs/robustness.md (section 6) with and without the echo. The paper's "
        'configuration (config/variants/paper.yaml) is eta = 2, rho = 3, start = fixed, '
        'chosen by measurement: eta 1.5-2.5 with rho 2-5 meets every paper threshold from the '
        "paper's x0; eta >= 5 diverges for small rho with start = fixed."),
    'rho': (
        'Chosen with eta (see there): rho = 0 drifts, rho >= 1 bounds W.'),
    'start': (
        'measured removes the start-up transient x(0) - xhat0 that makes the neural dsmc '
        "of the paper's configuration diverge from a sixth of the initial states of "
        '[-2.5, 2.5]^2 (docs/robustness.md), and admits the higher eta and rho.'),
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
    """Return the YAML text of one node's file."""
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
        if s.periods is not None:
            # unset, so that it follows dt; the value shown is the one at the paper's dt
            lines.append(f'{indent}# {key}: {_yaml_value(s.default)}'
                         f'  # unset: {s.periods:g} periods of dt')
            return
        lines.append(f'{indent}{key}: {_yaml_value(s.default)}')

    for s in flat:
        emit(s, s.name, '    ')
    for group, members in groups.items():
        lines.append(f'    {group}:')
        for s in members:
            emit(s, s.name.split('.', 1)[1], '      ')
    return '\n'.join(lines) + '\n'


def render_paper() -> str:
    """Return the YAML text of variants/paper.yaml (``params.paper_overlay``)."""
    lines = [PAPER_HEADER.rstrip('\n')]
    for section, values in params.paper_overlay().items():
        lines += [f'{section}:', '  ros__parameters:']
        for name, value in values.items():
            default = next(s.default for s in params.SPECS[section] if s.name == name)
            lines.append(f'    {name}: {_yaml_value(value)}  # default {_yaml_value(default)}')
    return '\n'.join(lines) + '\n'


FILES = {
    params.COMMON_SECTION: 'common.yaml',
    'plant_sim': 'plant_sim.yaml',
    'neural_observer': 'neural_observer.yaml',
    'controller': 'controller.yaml',
}


TABLE_BEGIN = '<!-- parameter table: generated by `python -m ndsmc_core.configgen --docs '\
    'docs/nodes.md`; do not edit by hand -->'
TABLE_END = '<!-- end of the generated parameter table -->'


def _cell(text: str) -> str:
    return str(text).replace('|', '\\|').replace('\n', ' ')


def params_table() -> str:
    """Return the Markdown table of every parameter of every node, from the specs.

    One row per (node, parameter): type, default, live or read-only (with the reason),
    the ROS range of a scalar number, and the rule. Common (``/**``) parameters are
    listed once under ``/**``.
    """
    lines = ['| node | parameter | type | default | live? | range | rule |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    seen = set()
    for node in (params.COMMON_SECTION,) + params.ALL_NODES:
        for s in params.SPECS[node]:
            if node != params.COMMON_SECTION and s in params.COMMON_SPECS:
                continue
            if (node, s.name) in seen:
                continue
            seen.add((node, s.name))
            rng = s.ros_range()
            rng_text = '' if rng is None else (
                ('(0' if rng[0] == sys.float_info.min else f'[{rng[0]:g}') + ', '
                + ('inf)' if rng[1] >= min(sys.float_info.max, 2 ** 62) else f'{rng[1]:g}]'))
            live = 'live' if s.live else f'read-only: {s.reason}'
            default = f'`{_yaml_value(s.default)}`' + (
                '' if s.periods is None else f' ({s.periods:g} dt)')
            lines.append(f'| `{node}` | `{s.name}` | {s.type} | {default} | '
                         f'{_cell(live)} | {rng_text} | {_cell(s.rule)} |')
    return '\n'.join(lines) + '\n'


def update_docs(path: pathlib.Path) -> bool:
    """Replace the generated table in ``path`` (between the markers); True if changed."""
    text = path.read_text(encoding='utf-8')
    start, end = text.index(TABLE_BEGIN), text.index(TABLE_END)
    new = text[:start] + TABLE_BEGIN + '\n\n' + params_table() + '\n' + text[end:]
    if new != text:
        path.write_text(new, encoding='utf-8')
    return new != text


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['--docs'] and len(argv) <= 2:
        update_docs(pathlib.Path(argv[1] if len(argv) > 1 else 'docs/nodes.md'))
        return 0
    if len(argv) > 1 or (argv and argv[0].startswith('-')):
        # --help, a typo of --docs, or more than one directory: nothing is written
        print(__doc__.strip().split('\n\n')[0] if argv[:1] in (['-h'], ['--help'])
              else f'configgen: unexpected arguments {argv!r}; expected [DIR] or --docs '
                   '[FILE]', file=sys.stderr)
        return 0 if argv[:1] in (['-h'], ['--help']) else 2
    out = pathlib.Path(argv[0] if argv else 'config')
    out.mkdir(parents=True, exist_ok=True)
    for section, name in FILES.items():
        (out / name).write_text(render(section), encoding='utf-8')
    (out / PAPER_FILE).parent.mkdir(exist_ok=True)
    (out / PAPER_FILE).write_text(render_paper(), encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
