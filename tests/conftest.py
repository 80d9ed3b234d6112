import pathlib
import signal
import sys

import pytest

TESTS = pathlib.Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

# The graph tests end open-ended runs with SIGINT, as Ctrl-C does. A suite started as a
# background job of a non-interactive shell (`make test &`) inherits SIGINT ignored, the
# nodes and run_loop.sh would inherit that too, and bash cannot trap a signal ignored on
# entry: every such run would hang until its timeout. A handler here (reset to the
# default at exec) gives the children the disposition they have under a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def ros_domain():
    """A ROS domain id of this test's own (see rosgraph.domain_id)."""
    import rosgraph
    with rosgraph.domain_id() as did:
        yield did
