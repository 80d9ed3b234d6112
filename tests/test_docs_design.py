"""docs/design.md names only what exists, with the arguments it has.

Three kinds of names are checked:

- a dotted name ``ndsmc_core.module.Name[.attr]`` anywhere on the page is imported and
  resolved; written as a call, ``ndsmc_core.x.Y(a, b)``, each argument name must be a
  parameter of its signature (a stale signature fails);
- a dotted name of the other packages (``ndsmc.``, ``ndsmc_bag.``, ``ndsmc_analysis.``)
  is found in their source (parsed, not imported: the nodes need rclpy);
- a name without a module in backticks (a class ``LockstepScheduler``, a method
  ``Schedule.cursor``, a function call ``read_run(path)``) must be defined in one of
  the four packages, wherever it lives; a class of ndsmc_core is checked against its
  signature too. The names of the API block (``from ndsmc_core import ...``) resolve
  in those modules.
"""

import ast
import functools
import importlib
import inspect
import pathlib
import pkgutil
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DESIGN = ROOT / 'docs' / 'design.md'
SRC = ROOT / 'ros2_ws' / 'src'
OTHER_PACKAGES = ('ndsmc', 'ndsmc_bag', 'ndsmc_analysis')

#: Names of other projects the page mentions in backticks (rclpy, std_msgs).
EXTERNAL = {'EventsExecutor', 'SingleThreadedExecutor', 'Float64MultiArray'}

_DOTTED = re.compile(r'(?<![\w./-])((?:ndsmc_core|ndsmc_bag|ndsmc_analysis|ndsmc)'
                     r'(?:\.[A-Za-z_]\w*)+)(\(([^()]*)\))?')
_BARE = re.compile(r'^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)(\(([^()]*)\))?$')


def _text() -> str:
    return DESIGN.read_text(encoding='utf-8')


def _arg_names(args: str):
    """Return the parameter names of a call as written in the doc (``a, b=1, *, c``)."""
    names = []
    for part in args.replace('\n', ' ').split(','):
        name = part.split('=')[0].strip()
        if name in ('', '*', '...') or name.startswith('**'):
            continue
        if not re.fullmatch(r'[A-Za-z_]\w*', name):
            return None      # an expression, not a list of parameter names
        names.append(name)
    return names


def _resolve_core(dotted: str):
    """Import the longest module prefix of ``dotted`` and get the rest as attributes."""
    parts = dotted.split('.')
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module('.'.join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = _attribute(obj, attr)
        return obj
    raise ImportError(dotted)


def _attribute(obj, attr: str):
    """``getattr``, or for a class an attribute its methods set on ``self`` (``.events``)."""
    if hasattr(obj, attr) or not inspect.isclass(obj):
        return getattr(obj, attr)
    source = inspect.getsource(obj)
    assert re.search(rf'self\.{attr}\b\s*(:[^=\n]*)?=', source), \
        f'{obj.__qualname__} has no attribute {attr}'
    return None


def _check_signature(obj, args, where: str) -> None:
    names = _arg_names(args)
    if names is None or obj is None:
        return
    sig = inspect.signature(obj)
    params = [p for p in sig.parameters.values() if p.name != 'self']
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return
    known = [p.name for p in params]
    unknown = [n for n in names if n not in known]
    assert not unknown, (f'docs/design.md: {where} names {unknown}, not parameters of '
                         f'{obj.__qualname__}{sig}')
    order = [known.index(n) for n in names]
    assert order == sorted(order), (f'docs/design.md: {where}: arguments out of the order '
                                    f'of {obj.__qualname__}{sig}')


@functools.lru_cache(maxsize=None)
def _core_modules():
    import ndsmc_core
    names = ['ndsmc_core']
    for info in pkgutil.walk_packages(ndsmc_core.__path__, 'ndsmc_core.'):
        names.append(info.name)
    return [importlib.import_module(n) for n in names]


@functools.lru_cache(maxsize=None)
def _source_definitions():
    """``qualname -> True`` of every class, function and method of the other packages."""
    defs = {}
    for pkg in OTHER_PACKAGES:
        for path in sorted((SRC / pkg / pkg).rglob('*.py')):
            module = '.'.join(path.relative_to(SRC / pkg).with_suffix('').parts)
            module = module[:-len('.__init__')] if module.endswith('.__init__') else module
            tree = ast.parse(path.read_text(encoding='utf-8'))
            defs[module] = True
            for node in tree.body:
                names = []
                if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
                    names = [node.name]
                    if isinstance(node, ast.ClassDef):
                        defs.update({f'{module}.{node.name}.{n.name}': True
                                     for n in node.body
                                     if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))})
                        defs.update({f'{node.name}.{n.name}': True for n in node.body
                                     if isinstance(n, (ast.FunctionDef,
                                                       ast.AsyncFunctionDef))})
                elif isinstance(node, ast.Assign):
                    names = [t.id for t in node.targets if isinstance(t, ast.Name)]
                for n in names:
                    defs[f'{module}.{n}'] = True
                    defs[n] = True
    return defs


def _dotted_names():
    return sorted({(m.group(1).rstrip('.'), m.group(3)) for m in _DOTTED.finditer(_text())},
                  key=lambda p: (p[0], p[1] or ''))


def _backticked():
    text = re.sub(r'```.*?```', '', _text(), flags=re.S)
    return sorted(set(re.findall(r'`([^`\n]+)`', text)))


def _api_block():
    blocks = [b for b in re.findall(r'```python\n(.*?)```', _text(), flags=re.S)
              if 'from ndsmc_core import' in b]
    assert blocks, 'docs/design.md: the API block (from ndsmc_core import ...) is missing'
    return blocks[0]


@pytest.mark.parametrize('name,args', _dotted_names())
def test_every_dotted_name_exists(name, args):
    if name.startswith('ndsmc_core'):
        obj = _resolve_core(name)
        if args is not None:
            _check_signature(obj, args, f'{name}({args})')
        return
    defs = _source_definitions()
    assert name in defs, f'docs/design.md names {name}, which is not in ros2_ws/src'


def test_bare_names_are_defined_somewhere():
    """A class or function named without its module is defined in one of the packages.

    Classes may move between modules (inputs.py -> plant_stepping.py, say), so the page
    names them without a module and this accepts any module.
    """
    core = _core_modules()
    defs = _source_definitions()
    checked, missing = 0, []
    for token in _backticked():
        m = _BARE.match(token)
        if m is None or m.group(1).startswith(('ndsmc_core', 'ndsmc')):
            continue
        first, *rest = m.group(1).split('.')
        is_class = first[0].isupper() and any(c.islower() for c in first)
        if not is_class and m.group(2) is None:
            continue           # a parameter, a field or a value, not code
        if first in EXTERNAL:
            continue
        checked += 1
        found = None
        for mod in core:
            obj = mod.__dict__.get(first)
            if obj is not None and getattr(obj, '__module__', None) == mod.__name__:
                found = obj
                break
        if found is not None:
            for attr in rest:
                found = _attribute(found, attr)
            if m.group(2) is not None:
                _check_signature(found, m.group(3), token)
        elif m.group(1) not in defs:
            missing.append(token)
    assert not missing, f'docs/design.md names what no package defines: {missing}'
    assert checked >= 5, 'docs/design.md: expected the moving classes named without module'


def test_the_api_block_resolves():
    block = _api_block()
    imported = re.search(r'from ndsmc_core import \(?([^)]*?)\)?\n\n', block, flags=re.S)
    modules = [m.strip() for m in imported.group(1).replace('\n', ' ').split(',') if m.strip()]
    pattern = re.compile(r'(?<![\w.])(' + '|'.join(modules)
                         + r')((?:\.[A-Za-z_]\w*)+)(\(([^()]*)\))?')
    checked = 0
    for m in pattern.finditer(block):
        name = f'ndsmc_core.{m.group(1)}{m.group(2)}'
        obj = _resolve_core(name)
        if m.group(3) is not None:
            _check_signature(obj, m.group(4), f'{m.group(0)}')
        checked += 1
    assert checked > 20


def test_a_stale_signature_is_caught():
    """The check itself: the signature the page once had for CommandPairing fails it."""
    obj = _resolve_core('ndsmc_core.inputs.CommandPairing')
    with pytest.raises(AssertionError, match='max_gap'):
        _check_signature(obj, 'sync, max_pending, max_gap', 'CommandPairing')
    _check_signature(obj, 'sync, max_pending', 'CommandPairing')
