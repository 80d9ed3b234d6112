"""The ament linters the ROS 2 examples carry, over every package of ros2_ws/src and scripts/.

ament_flake8 with its own configuration (max line 99, single quotes, Google import
order, flake8-docstrings, -builtins, -comprehensions); ament_pep257 with the numpy
convention (the house docstring style; ament's default convention wants the summary on
the docstring's second line, which numpydoc does not) and, like ament_flake8's
configuration, without the missing-docstring checks D100-D107.
"""

import pathlib

from ament_flake8.main import main_with_errors as flake8_main
from ament_pep257.main import main as pep257_main
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (ROOT / 'ros2_ws' / 'src').glob('*/package.xml')) + [
    ROOT / 'scripts']


@pytest.mark.parametrize('pkg', PACKAGES, ids=lambda p: p.name)
def test_flake8(pkg, capsys):
    rc, errors = flake8_main(argv=[str(pkg)])
    assert rc == 0, f'{len(errors)} flake8 errors in {pkg.name}:\n' + '\n'.join(errors)


@pytest.mark.parametrize('pkg', PACKAGES, ids=lambda p: p.name)
def test_pep257(pkg, capsys):
    rc = pep257_main(argv=[str(pkg), '--convention', 'numpy', '--add-ignore',
                           'D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D107'])
    out = capsys.readouterr().out
    assert rc == 0, f'pep257 errors in {pkg.name}:\n' + '\n'.join(
        line for line in out.splitlines() if not line.startswith('checking'))
