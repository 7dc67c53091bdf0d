"""The control laws of one tick, each written once (vehicle/jit.py): the command filters,
the position loop, the four adaptive backstepping laws and their estimates, and the
entry points that fly a tick and mix it (``fc.laws.tick``). The ``python`` backend runs
these functions as they are, the ``numba`` backend compiles the same functions.

The dataclass functions (``altitude_law``, ``angle_law``, ``command_filter_step``,
``horizontal_accel``, ``position_control_step``, ...) are the edge for callers that hold
frozen dataclasses (the thesis reproduction, the tests): they pack their arguments and
call the same kernels.
"""
