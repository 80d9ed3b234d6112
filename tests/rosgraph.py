"""Helpers for tests that run the real node graph in separate processes over DDS.

Each test gets its own ROS_DOMAIN_ID, held by an exclusive file lock for as long as the
test runs, so that parallel test sessions on one machine never share a domain.
Discovery is limited to localhost.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pathlib
import tempfile

LOCK_DIR = pathlib.Path(tempfile.gettempdir()) / 'ndsmc-domain-locks'
DOMAIN_RANGE = range(1, 101)


@contextlib.contextmanager
def domain_id():
    """Yield a free ROS domain id, locked against other processes until exit."""
    LOCK_DIR.mkdir(exist_ok=True)
    for did in DOMAIN_RANGE:
        fh = open(LOCK_DIR / f'{did}.lock', 'w')
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        try:
            yield did
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError(f'no free ROS domain id in {DOMAIN_RANGE}')


# The node id of the running test when it may not start node processes (its tier is not
# graph or realtime: tests/conftest.py), else None.
PROCESSES_FOR = None


def ros_env(did: int, **extra) -> dict:
    """The environment for a node process of a test on domain ``did``."""
    if PROCESSES_FOR is not None:
        raise RuntimeError(f'{PROCESSES_FOR} starts a node process but is not in the graph '
                           f'tier: mark its module `pytestmark = pytest.mark.graph` '
                           f'(tests/conftest.py, tiers)')
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(did)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.update({k: str(v) for k, v in extra.items()})
    return env
