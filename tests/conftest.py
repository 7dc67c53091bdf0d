"""Suite-wide isolation: fc-sim processes started by tests never read or write the user's state.

fc-sim keeps its parameter store under $XDG_STATE_HOME/fc-sim; every process a
test starts inherits this temporary folder instead of the user's.
"""
import os
import tempfile

os.environ["XDG_STATE_HOME"] = tempfile.mkdtemp(prefix="fcsim-test-state-")
