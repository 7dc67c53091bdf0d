"""N independent rigid-body quadrotors stepped together: the scalar plant looped over vehicles.

``BatchPlant`` is ``sitl.Plant("rigid_body", battery=None)`` for N vehicles at once,
and it is literally that plant's model: ``batch_step`` loops over the vehicles and
runs, for each, the scalar plant's kernels (``sitl.plant_kernel``: the command
handling ``sanitize`` and the sub-step loop ``substeps``: RK4 of
``sitl.models.rigid_body``, quaternion renormalisation, the no-lag rotor copy and the
ground contact after every sub-step). Each vehicle therefore follows ``sitl.Plant``
bit for bit. No battery, no ideal actuator, no thesis model.

Layout: the state is held vehicle-major, ``(N, 17)`` C-contiguous (``state`` is a
read-only view of it), the applied commands ``(N, 4)``, the clocks and ground flags
``(N,)``; the kernel sees them flat, vehicle i at offset 17·i (4·i). The RK4 scratch
is one work row allocated in ``__init__``.

Backends (one source, ``vehicle.jit``): ``backend="python"`` (default) runs
``batch_step`` as it stands, a Python loop over the vehicles on lists (the arrays are
copied to lists and back around the call: numba is never imported); ``"numba"`` runs
``vehicle.jit.compiled(batch_step)`` on the arrays themselves, one compiled call per
step; ``"auto"`` takes numba if it is importable. Both give the same bits. (There is
no separate numpy formulation any more: the former ``"numpy"`` backend is gone.)
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.jit import compiled, jitable
from vehicle.types import VehicleState

from sitl import plant_kernel as K
from sitl.models import rigid_body
from sitl.models.rigid_body import STATE_SIZE
from sitl.plant import resolve_backend
from sitl.plant_kernel import P_HI, P_LO, SCRATCH_SIZE, sanitize, substeps

BACKENDS = ("python", "numba", "auto")


@jitable
def batch_step(x, cmd, omega, on_ground, t, work, p, dt, n_sub):
    """Step every vehicle in place by dt (s, >= 0) under its command; returns nothing.

    x: the N·17 states, flat (vehicle i at 17·i); cmd: N·4, receives the commands as
    applied; omega: N·4, the raw commands, rad/s; on_ground: N flags; t: N clocks, s;
    work: the RK4 scratch (``SCRATCH_SIZE``); p: ``pack_params(...)`` (ground contact
    on); n_sub: RK4 sub-steps per step. dt == 0 only records the commands.
    """
    lo, hi = p[P_LO], p[P_HI]
    for i in range(len(t)):
        xo = STATE_SIZE * i
        co = 4 * i
        for j in range(4):
            cmd[co + j] = sanitize(omega[co + j], lo, hi, False)
        if dt > 0.0:
            on_ground[i] = substeps(x, xo, cmd, co, work, 0, dt, n_sub, p, True)
            t[i] = t[i] + dt


def _reset_rows(x, n: int) -> list[bool]:
    """``Plant.reset`` of every row of the flat state list x: quaternion renormalised, a
    vehicle with d >= 0 put on the ground; returns the ground flags."""
    out = []
    for i in range(n):
        xo = STATE_SIZE * i
        rigid_body.normalize(x, xo)
        g = x[xo + 2] >= 0.0
        if g:
            K.put_on_ground(x, xo)
        out.append(g)
    return out


class BatchPlant:
    """N independent rigid-body quadrotor plants stepped together (see module docstring).

    n: number of vehicles (>= 1). They start at rest at the origin, rotors
        stopped, on the ground (like ``Plant()``).
    airframe, geometry: shared by all vehicles (``vehicle``).
    substeps: RK4 sub-steps per ``step``; the ground contact is applied after each.
    backend: ``"python"`` (default), ``"numba"`` (ImportError without numba) or
        ``"auto"`` (numba if importable); ``self.backend`` is the one in use.
    """

    def __init__(self, n: int, airframe: Airframe = THESIS_AIRFRAME,
                 geometry: FrameGeometry = PLUS, substeps: int = 1,
                 backend: str = "python") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown batch backend {backend!r}; known: {BACKENDS}")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        airframe.validate()
        n = int(n)
        self.n = n
        self.airframe = airframe
        self.geometry = geometry
        self.substeps = substeps
        self.params = rigid_body.RigidBodyParams(airframe, geometry, motor_lag=True)
        self.backend = resolve_backend(backend, "BatchPlant")
        f8 = np.float64
        self._x = np.zeros((n, STATE_SIZE), f8)        # the states, vehicle-major
        self._cmd = np.zeros((n, 4), f8)               # last commands as applied
        self._t = np.zeros(n, f8)                      # per-vehicle clocks, s
        self._on_ground = np.zeros(n, bool)
        self._xf, self._cmdf = self._x.reshape(-1), self._cmd.reshape(-1)   # flat views
        packed = K.pack_params(self.params, ground=True)
        if self.backend == "numba":
            self._step = compiled(batch_step)
            self._p = packed
            self._work = np.zeros(SCRATCH_SIZE, f8)
        else:
            self._p = packed.tolist()
            self._work = [0.0] * SCRATCH_SIZE
        self._state_view = self._x.view()              # live, read-only (N, 17) view
        self._state_view.flags.writeable = False
        self.reset(self._x)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_states(cls, states: Sequence[VehicleState], airframe: Airframe = THESIS_AIRFRAME,
                    geometry: FrameGeometry = PLUS, substeps: int = 1,
                    backend: str = "python") -> "BatchPlant":
        """A batch starting from one ``VehicleState`` per vehicle (clocks from their time_s)."""
        states = list(states)
        plant = cls(len(states), airframe, geometry, substeps, backend)
        x = np.array([rigid_body.from_vehicle_state(s) for s in states], dtype=np.float64)
        plant.reset(x, time_s=[s.time_s for s in states])
        return plant

    def reset(self, states: np.ndarray, time_s: float | Sequence[float] | np.ndarray = 0.0) -> None:
        """Set every vehicle's state, ``states`` shape (N, 17) (layout of ``rigid_body``).

        As ``Plant.reset``: the quaternion is renormalised, a vehicle with d >= 0 is
        put on the ground, and the last command becomes the rotor speeds.
        time_s: the clock(s), a scalar or one per vehicle.
        """
        x = np.asarray(states, dtype=np.float64)
        if x.shape != (self.n, STATE_SIZE):
            raise ValueError(f"states must have shape ({self.n}, {STATE_SIZE}), got {x.shape}")
        t = np.broadcast_to(np.asarray(time_s, dtype=np.float64), (self.n,))
        xl = x.reshape(-1).tolist()                   # a copy (x may be a view of self._x)
        self._on_ground[...] = _reset_rows(xl, self.n)
        self._xf[...] = xl
        self._t[...] = t
        self._cmd[...] = self._x[:, 13:17]

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> np.ndarray:
        """The states, (N, 17) float64, a read-only view (copy it to keep it)."""
        return self._state_view

    @property
    def time_s(self) -> np.ndarray:
        """Per-vehicle clocks, (N,), read-only view."""
        v = self._t.view()
        v.flags.writeable = False
        return v

    @property
    def on_ground(self) -> np.ndarray:
        """(N,) bool, read-only view: resting on the ground (contact model)."""
        v = self._on_ground.view()
        v.flags.writeable = False
        return v

    @property
    def command_rad_s(self) -> np.ndarray:
        """The last commands as applied (clipped, NaN -> omega_min), (N, 4), read-only view."""
        v = self._cmd.view()
        v.flags.writeable = False
        return v

    def to_state(self, i: int) -> VehicleState:
        """Vehicle i as a ``VehicleState`` (as ``Plant.state``)."""
        return rigid_body.to_vehicle_state(self._x[i].tolist(), float(self._t[i]),
                                           bool(self._on_ground[i]))

    def to_states(self) -> list[VehicleState]:
        return [self.to_state(i) for i in range(self.n)]

    # ------------------------------------------------------------------- step
    def step(self, omega_cmd: np.ndarray, dt_s: float) -> np.ndarray:
        """Advance every vehicle dt_s seconds holding its rotor speed commands.

        omega_cmd: (N, 4) rad/s (motors 1..4); clipped to the motor range, a
        non-finite entry becomes omega_min. Returns ``state``.
        """
        dt_s = float(dt_s)
        if not math.isfinite(dt_s) or dt_s < 0.0:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        c = np.asarray(omega_cmd, dtype=np.float64)
        if c.shape != (self.n, 4):
            raise ValueError(f"omega_cmd must have shape ({self.n}, 4), got {c.shape}")
        if self.backend == "numba":
            if not c.flags.c_contiguous:
                c = np.ascontiguousarray(c)
            self._step(self._xf, self._cmdf, c.ravel(), self._on_ground, self._t,
                       self._work, self._p, dt_s, self.substeps)
            return self._state_view
        x, cmd, g, t = self._xf.tolist(), self._cmdf.tolist(), self._on_ground.tolist(), \
            self._t.tolist()
        batch_step(x, cmd, c.ravel().tolist(), g, t, self._work, self._p, dt_s,
                   self.substeps)
        self._xf[...] = x
        self._cmdf[...] = cmd
        self._on_ground[...] = g
        self._t[...] = t
        return self._state_view
