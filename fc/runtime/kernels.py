"""The compiled kernels a FlightController flies on: which they are, how they are loaded.

Two forms of the same three entry points (``fc.laws.tick.fly_position``, ``fly_attitude``
and the filter's ``fc.estimation.ekf.ekf_tick``): numba's JIT, compiled or loaded from
numba's cache (``compiled_laws``, ``Estimator.load_compiled``), and the module built ahead
of time (``vehicle.aot``, AOT_MODULE, from ``aot_exports``). Both are made of the same
example calls (``example_calls``), so they get the same argument types.
"""
from __future__ import annotations

# numba: ahead-of-time signatures (vehicle.aot: an edit of this file builds them afresh)

import numpy as np

from fc.estimation import ekf
from fc.estimation.estimator import Estimator
from fc.laws import tick as laws
from fc.params import ParamStore, controller_gains
from mixer import Mixer
from vehicle import aot
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS
from vehicle.jit import entry_point

#: the compiled kernels a FlightController flies on (numba's cache index names)
KERNEL_ENTRIES = ("tick.fly_position", "tick.fly_attitude", "ekf.ekf_tick")
#: the same three entry points built ahead of time (vehicle.aot; fcsim.kernels builds it)
AOT_MODULE = "fc_kernels"
#: how a deferred load compiles them on a cold cache: the laws and the filter in two child
#: interpreters at once (vehicle.jit.background_loader; about 6 s of CPU each, the plant's
#: child beside them 8.5 s: on 3 free cores a first run's compile is done in ~9 s)
COMPILE_IN_CHILD = (
    "from fc.runtime.kernels import load_law_kernels; load_law_kernels()",
    "from fc.runtime.kernels import load_estimator_kernel; load_estimator_kernel()")


def compiled_laws(params_arr, mixer_arr) -> tuple:
    """The compiled entries of ``fly_position`` and ``fly_attitude`` for float64 arrays of
    these parameters and mixer (``vehicle.jit.entry_point``: no per-call dispatch), each
    compiled or loaded from numba's cache and flown once on a scratch state (the first call
    is what loads it)."""
    from vehicle.jit import compiled
    fly_position = compiled(laws.fly_position)
    fly_attitude = compiled(laws.fly_attitude)
    args_p, args_a = example_calls(params_arr, mixer_arr)
    fly_position(*args_p)
    fly_attitude(*args_a)
    return entry_point(fly_position, args_p), entry_point(fly_attitude, args_a)


def example_calls(params_arr, mixer_arr) -> tuple[tuple, tuple]:
    """Arguments of a call of ``fly_position`` and of ``fly_attitude`` on a scratch state,
    of the types a flying tick passes: what the JIT path is warmed with and the
    ahead-of-time module's signatures are made of."""
    S = laws.new_state()
    P = np.array(params_arr, dtype=np.float64)
    M = np.array(mixer_arr, dtype=np.float64)
    laws.init_state(S, 1.0, 0.0, 0.0, 0.0)
    args_p = (S, P, M, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
              True, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0, 5.0, 1.0, 0)
    args_a = (S, P, M, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
              0.0, 0.0, 0.0, False, 0.0, True, 0.5, 0)
    return args_p, args_a


def _default_arrays() -> tuple[np.ndarray, np.ndarray]:
    """The laws' parameters and mixer of a default FlightController (the thesis airframe,
    the '+' frame, 500 Hz): what the example calls are made of."""
    mixer = Mixer.from_airframe(THESIS_AIRFRAME, PLUS)
    params = laws.pack_params(controller_gains(ParamStore()), THESIS_AIRFRAME,
                              mixer.max_thrust_n, 1.0 / 500.0, PLUS)
    return params, np.array(mixer._m)


def _estimator() -> Estimator:
    return Estimator(ParamStore(), THESIS_AIRFRAME.gravity_m_s2)


def aot_exports() -> list[tuple[str, object, tuple]]:
    """The ahead-of-time module AOT_MODULE (``vehicle.aot.build``): the laws' two entry
    points and the filter's, with the argument types the JIT path is warmed with."""
    args_p, args_a = example_calls(*_default_arrays())
    return [("fly_position", laws.fly_position, args_p),
            ("fly_attitude", laws.fly_attitude, args_a),
            ("ekf_tick", ekf.ekf_tick, _estimator().example_call())]


def load_kernels() -> None:
    """Compile, or load from numba's cache, the kernels a numba FlightController flies on
    (KERNEL_ENTRIES): what fcsim.kernels.warm_up does (the JIT path: not the module built
    ahead of time)."""
    with aot.jit_only():
        load_law_kernels()
        load_estimator_kernel()


def load_law_kernels() -> None:
    """The laws' two kernels of ``load_kernels`` alone: one of a first run's two compiles in
    a child (COMPILE_IN_CHILD), beside the filter's."""
    compiled_laws(*_default_arrays())


def load_estimator_kernel() -> None:
    """The filter's kernel of ``load_kernels`` alone (``fc.estimation.ekf.ekf_tick``): the
    other compile in a child of a first run."""
    _estimator().load_compiled()
