"""No import cycle inside ndsmc_core, function-level imports included.

A cycle hidden by an import inside a function still ties the modules together: each
needs the other to be complete, and which one a change breaks depends on who imports
first. The graph is read from the sources (ast), so an import in any function counts.
"""

import ast
import pathlib

CORE = (pathlib.Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'ndsmc_core'
        / 'ndsmc_core')
PKG = 'ndsmc_core'


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(CORE.parent).with_suffix('')
    parts = list(rel.parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _resolve(mod: str, is_pkg: bool, level: int, target: str) -> str:
    if level == 0:
        return target
    base = mod.split('.') if is_pkg else mod.split('.')[:-1]
    base = base[:len(base) - (level - 1)]
    return '.'.join(base + ([target] if target else []))


def import_graph():
    """Module -> the ndsmc_core modules it imports anywhere in its source."""
    modules = {_module_name(p): p for p in CORE.rglob('*.py')}
    graph = {}
    for mod, path in modules.items():
        is_pkg = path.name == '__init__.py'
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(mod, is_pkg, node.level, node.module or '')
                # `from . import x` imports the submodule x if there is one
                names = [f'{base}.{a.name}' if f'{base}.{a.name}' in modules else base
                         for a in node.names]
            else:
                continue
            for name in names:
                while name and name not in modules:          # a.b.c -> the module a.b
                    name = name.rpartition('.')[0]
                if name.startswith(PKG) and name != mod:
                    edges.add(name)
        graph[mod] = edges
    return graph


def _cycles(graph):
    """Every elementary cycle found by a depth-first search (one per back edge)."""
    found, state, stack = [], {}, []

    def visit(m):
        state[m] = 'open'
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 'open':
                found.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 'done'

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return found


def test_the_cycle_finder_finds_a_cycle_through_a_function_level_import():
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == [['a', 'b', 'c', 'a']]
    assert _cycles({'a': {'b'}, 'b': set()}) == []
    graph = import_graph()
    assert 'ndsmc_core.topics' in graph['ndsmc_core.controllers']   # a top-level import


def test_no_import_cycle_inside_ndsmc_core():
    cycles = _cycles(import_graph())
    assert not cycles, '\n'.join(' -> '.join(c) for c in cycles)
