"""Suite-wide isolation: fc-sim processes started by tests never read or write the user's state;
pymavlink speaks MAVLink 2 in every test process.

fc-sim keeps its parameter store under $XDG_STATE_HOME/fc-sim; every process a
test starts inherits this temporary folder instead of the user's.
"""
import os
import tempfile

os.environ["XDG_STATE_HOME"] = tempfile.mkdtemp(prefix="fcsim-test-state-")
# every test is a MAVLink 2 peer of the vehicle: pymavlink picks its wire version (and the
# message classes) from this when it is first imported, whichever test module imports it
os.environ["MAVLINK20"] = "1"


def pytest_sessionstart(session):
    """Compile (first run after an install, ~20 s) or load the numba kernels once, up front.

    Every fc-sim and plant process the tests start then loads them from numba's
    on-disk cache instead of compiling them while a test waits for a heartbeat.
    FCSIM_TEST_NO_WARM_UP=1 skips it (a quick run of tests that start no process).
    """
    if os.environ.get("FCSIM_TEST_NO_WARM_UP"):
        return
    from fcsim.kernels import warm_up
    warm_up()


import pytest  # noqa: E402


@pytest.fixture
def jit_path():
    """The numba backend on numba's JIT in this test, not on the modules built ahead of
    time (vehicle.aot): the deferred load, the dispatcher's entry points."""
    from vehicle import aot
    with aot.jit_only():
        yield
