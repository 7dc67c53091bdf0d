"""N independent rigid-body quadrotors integrated together with numpy.

``BatchPlant`` is ``sitl.Plant("rigid_body")`` for N vehicles at once: the same
17-state model (``sitl.models.rigid_body``), the same fixed-step RK4 with
``substeps`` sub-steps under a zero-order-held command, the same command handling
(clipped to [omega_min, omega_max]; a non-finite command becomes omega_min), the
same quaternion renormalisation and the same ground contact (``sitl.plant``),
applied with masks. Only the floating-point ordering differs from ``Plant``
(results agree to ~1e-12). No battery, no ideal actuator, no thesis model.

Layout: the state is held component-major, ``(17, N)`` C-contiguous, so every
component is a contiguous row for the elementwise kernels; ``state`` is its
``(N, 17)`` transpose (a read-only view, float64). The numba backend holds it
vehicle-major instead (``(N, 17)`` C-contiguous, ``state`` then contiguous). Every buffer the step needs
(k1..k4, the trial state, the derivative's temporaries) is allocated once, in
``__init__``; a step does no per-vehicle Python work.

Backends: ``backend="numpy"`` (default, the reference) runs the elementwise kernels
below; ``"numba"`` runs one compiled call per step (``sitl.batch_jit.batch_step``),
a loop over the vehicles with the scalar plant's compiled sub-steps, which follows
``sitl.Plant`` bit for bit and the numpy path to ~1e-12; ``"auto"`` takes numba
if it imports. Only ``step`` differs; construction, ``reset`` and the views are shared.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import VehicleState

from sitl.models import rigid_body
from sitl.models.rigid_body import STATE_SIZE

BACKENDS = ("numpy", "numba", "auto")


def _load_batch_jit(required: bool):
    """sitl.batch_jit, or None if numba is missing and not required."""
    try:
        from sitl import batch_jit
    except ImportError as exc:
        if required:
            raise ImportError("BatchPlant(backend='numba') needs numba: pip install numba "
                              f"(or the 'fast' extra) [{exc}]") from exc
        return None
    return batch_jit


class BatchPlant:
    """N independent rigid-body quadrotor plants stepped together (see module docstring).

    n: number of vehicles (>= 1). They start at rest at the origin, rotors
        stopped, on the ground (like ``Plant()``).
    airframe, geometry: shared by all vehicles (``vehicle``).
    substeps: RK4 sub-steps per ``step``; the ground contact is applied after each.
    backend: ``"numpy"`` (reference), ``"numba"`` (ImportError without numba) or
        ``"auto"`` (numba if importable); ``self.backend`` is the one in use.
    """

    def __init__(self, n: int, airframe: Airframe = THESIS_AIRFRAME,
                 geometry: FrameGeometry = PLUS, substeps: int = 1,
                 backend: str = "numpy") -> None:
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
        (kp_m, g, kfx, kfy, kfz, r1, r2, r3, r4, ix, iy, iz, ixi, iyi, izi,
         kax, kay, kaz, inv_tau, *kp_scale) = self.params._c
        self._g = g
        self._inv_tau = inv_tau
        self._lagged = self.params.has_lag
        self._lo = airframe.omega_min_rad_s
        self._hi = airframe.omega_max_rad_s
        self._kp = airframe.kp_n_s2_rad2
        self._weight = airframe.weight_n
        rc = (r1, r2, r3, r4)
        # per stage s: [-ΣF/m, τx/Ix, τy/Iy, τz/Iz] = MF·f_s,  [-h_r/Ix, h_r/Iy] = MW·ω_s
        self._kp_scale = np.array(kp_scale)[:, None]
        self._mf = np.array([[-kp_m * a for a in kp_scale], [r[0] * ixi for r in rc],
                             [r[1] * iyi for r in rc],
                             [r[2] * izi for r in rc]])
        self._mw = np.array([[-r[3] * ixi for r in rc], [r[3] * iyi for r in rc]])
        self._kft = np.array([kfx, kfy, kfz])[:, None]
        # -Ω × (J·Ω) / J = jd ⊙ (qr, rp, pq)
        self._jd = np.array([(iy - iz) * ixi, (iz - ix) * iyi, (ix - iy) * izi])[:, None]
        self._kfaj = np.array([kax * ixi, kay * iyi, kaz * izi])[:, None]

        jit = _load_batch_jit(required=backend == "numba") if backend != "numpy" else None
        self.backend = "numba" if jit is not None else "numpy"
        f8 = np.float64
        if jit is None:
            self._x = np.zeros((STATE_SIZE, n), f8)   # the state, component-major
            self._cmd = np.zeros((4, n), f8)          # last command as applied
        else:  # the kernel works on rows: (N, 17) C-contiguous, seen here as (17, N)
            self._x = np.zeros((n, STATE_SIZE), f8).T
            self._cmd = np.zeros((n, 4), f8).T
            self._jit_step = jit.batch_step
            self._jit_params = jit.pack_params(self.params, ground=True)
            self._jit_work = jit.new_work()
        self._t = np.zeros(n, f8)                     # per-vehicle clock, s
        self._on_ground = np.zeros(n, bool)
        self._any_on_ground = True
        # RK4 on the core rows 3..12 (v, q, Ω); positions and rotors are done in closed form
        self._y = np.empty((10, n), f8)               # trial core state
        self._k = [np.empty((10, n), f8) for _ in range(4)]
        # rotors at the four stages, thrusts and what the core needs of them
        self._e = np.empty((4, n), f8)
        self._ws = np.empty((4, 4, n), f8)            # [rotor, stage, vehicle]
        self._fs = np.empty((4, 4, n), f8)
        self._sf = np.empty((4, 4, n), f8)            # [-ΣF/m, τ/J (3)] per stage
        self._sw = np.empty((2, 4, n), f8)            # [-h_r/Ix, h_r/Iy] per stage
        self._k2 = np.empty((4, n), f8)               # -2ΣF/m per stage
        self._kkg = np.empty((4, n), f8)              # -ΣF/m + g per stage
        self._tauj = np.empty((4, 3, n), f8)          # τ/J per stage, contiguous
        self._hrv = np.empty((4, 2, n), f8)
        # derivative temporaries
        self._t2 = np.empty((2, n), f8)
        self._u2 = np.empty((2, n), f8)
        self._t3 = np.empty((3, n), f8)
        self._g3 = np.empty((3, n), f8)
        self._e5q = np.empty((5, n), f8)
        self._e5o = np.empty((5, n), f8)
        self._p3 = np.empty((3, n), f8)
        # step temporaries
        self._q4 = np.empty((4, n), f8)
        self._nrm = np.empty(n, f8)
        self._fin = np.empty((4, n), bool)
        self._gb = np.empty(n, bool)
        self._views_x = self._core_views(self._x[3:13])
        self._views_y = self._core_views(self._y)
        self._views_k = [self._out_views(k) for k in self._k]
        self._state_view = self._x.T                  # live, read-only (N, 17) views
        self._state_view.flags.writeable = False
        self._x_rows = self._x.T                       # the numba kernel's (N, 17), (N, 4)
        self._cmd_rows = self._cmd.T

        self.reset(self._x.T)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_states(cls, states: Sequence[VehicleState], airframe: Airframe = THESIS_AIRFRAME,
                    geometry: FrameGeometry = PLUS, substeps: int = 1,
                    backend: str = "numpy") -> "BatchPlant":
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
        self._x[...] = x.T                      # copies (x may be a view of self._x)
        self._t[...] = t
        self._normalize_quaternion()
        self._on_ground.fill(False)
        self._any_on_ground = False
        ground = ~(self._x[2] < 0.0)            # Plant.reset: d >= 0
        if ground.any():
            self._put_on_ground(np.flatnonzero(ground))
        self._cmd[...] = self._x[13:17]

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
        v = self._cmd.T
        v.flags.writeable = False
        return v

    def to_state(self, i: int) -> VehicleState:
        """Vehicle i as a ``VehicleState`` (as ``Plant.state``)."""
        return rigid_body.to_vehicle_state(self._x[:, i].tolist(), float(self._t[i]),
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
            self._jit_step(self._x_rows, self._cmd_rows, c, self._on_ground, self._t,
                           self._jit_work, self._jit_params, dt_s, self.substeps)
            return self._state_view
        cmd, fin = self._cmd, self._fin
        ct = c.T
        np.maximum(ct, self._lo, out=cmd)       # NaN propagates, replaced below
        np.minimum(cmd, self._hi, out=cmd)
        np.isfinite(ct, out=fin)
        if not fin.all():
            np.logical_not(fin, out=fin)
            np.copyto(cmd, self._lo, where=fin)
        if dt_s == 0.0:
            return self.state
        h = dt_s / self.substeps
        for _ in range(self.substeps):
            self._rk4(h)
            self._normalize_quaternion()
            self._ground_contact()
        self._t += dt_s
        return self.state

    def _rk4(self, h: float) -> None:
        """One RK4 step of every vehicle (``sitl.integrator.rk4_step``, reorganised).

        The rotor lag is linear with a held input, so its RK4 stages are
        ω + a_s·(ω_cmd - ω) with scalar a_s; ζ̇ = v gives ζ + h·v + h²/6·(a1 + a2 + a3).
        Only (v, q, Ω) go through the four stage evaluations.
        """
        mul, add = np.multiply, np.add
        x, cmd, y, e = self._x, self._cmd, self._y, self._e
        k1, k2, k3, k4 = self._k
        w = x[13:17]
        xc = x[3:13]
        h2 = 0.5 * h
        z = h * self._inv_tau                     # 0 without lag
        a2 = 0.5 * z
        a3 = 0.5 * z * (1.0 - a2)
        a4 = z * (1.0 - a3)
        beta = z / 6.0 * (1.0 + 2.0 * ((1.0 - a2) + (1.0 - a3)) + (1.0 - a4))
        if not self._lagged:
            np.copyto(w, cmd)                     # no lag: the rotor speed is the command
        np.subtract(cmd, w, out=e)
        ws, fs = self._ws, self._fs
        mul(e[:, None, :], np.array([0.0, a2, a3, a4])[:, None], out=ws)
        add(ws, w[:, None, :], out=ws)
        np.abs(ws, out=fs)
        mul(fs, ws, out=fs)
        sf, sw = self._sf, self._sw
        np.matmul(self._mf, fs.reshape(4, -1), out=sf.reshape(4, -1))
        np.matmul(self._mw, ws.reshape(4, -1), out=sw.reshape(2, -1))
        mul(sf[0], 2.0, out=self._k2)
        add(sf[0], self._g, out=self._kkg)
        np.copyto(self._tauj, sf[1:4].transpose(1, 0, 2))
        np.copyto(self._hrv, sw.transpose(1, 0, 2))
        core, vx, vy, vk = self._core, self._views_x, self._views_y, self._views_k
        core(vx, vk[0], 0)
        mul(k1, h2, out=y)
        add(y, xc, out=y)
        core(vy, vk[1], 1)
        mul(k2, h2, out=y)
        add(y, xc, out=y)
        core(vy, vk[2], 2)
        mul(k3, h, out=y)
        add(y, xc, out=y)
        core(vy, vk[3], 3)
        # positions: ζ + h·v + h²/6·(a1 + a2 + a3)
        p3, t3 = self._p3, self._t3
        add(k1[0:3], k2[0:3], out=p3)
        add(p3, k3[0:3], out=p3)
        mul(p3, h * h / 6.0, out=p3)
        mul(x[3:6], h, out=t3)
        add(p3, t3, out=p3)
        add(x[0:3], p3, out=x[0:3])
        # core: x + h/6·(k1 + 2(k2 + k3) + k4)
        add(k2, k3, out=k2)
        mul(k2, 2.0, out=k2)
        add(k2, k1, out=k2)
        add(k2, k4, out=k2)
        mul(k2, h / 6.0, out=k2)
        add(xc, k2, out=xc)
        # rotors
        mul(e, beta, out=e)
        add(w, e, out=w)

    # ------------------------------------------------------------- derivative
    @staticmethod
    def _core_views(y: np.ndarray) -> tuple:
        """Views of a core state block (10, N) = (v, q, Ω) used by ``_core``."""
        return (y[0:3], y[3], y[4:6], y[5:3:-1], y[6], y[4:7],
                y[7:10], y[7], y[8], y[9], y[8:6:-1])

    @staticmethod
    def _out_views(k: np.ndarray) -> tuple:
        return (k[0:3], k[0], k[1], k[2], k[3], k[4:7], k[7:10], k[7:9])

    def _core(self, yv: tuple, kv: tuple, s: int) -> None:
        """(v̇, q̇, Ω̇) of ``rigid_body.state_derivative`` at RK4 stage s, every vehicle.

        The rotor terms of the stage come from ``_rk4`` (self._k2, _kkg, _tauj, _hrv).
        """
        mul, add, sub = np.multiply, np.add, np.subtract
        v, qw, q12, qyx, qz, qv, om, op, oq, orr, oqp = yv
        acc, a0, a1, a2, dq0, dqv, dom, dom01 = kv
        t2, u2, t3, g3, e5q, e5o = self._t2, self._u2, self._t3, self._g3, self._e5q, self._e5o
        # v̇ = -ΣF/m·(2(qxqz + qwqy), 2(qyqz - qwqx), 1 - 2(qx² + qy²)) + g·e_z - Kft⊙v/m
        mul(q12, qz, out=t2)
        mul(qyx, qw, out=u2)
        add(t2[0], u2[0], out=a0)
        sub(t2[1], u2[1], out=a1)
        mul(q12, q12, out=t2)
        add(t2[0], t2[1], out=a2)
        mul(acc, self._k2[s], out=acc)
        sub(self._kkg[s], a2, out=a2)
        mul(self._kft, v, out=t3)
        sub(acc, t3, out=acc)
        # Ω̇ = J⁻¹(τ - Ω × (J·Ω + h_r·e_z) - Kfa⊙Ω|Ω|)
        mul(oq, orr, out=g3[0])
        mul(orr, op, out=g3[1])
        mul(op, oq, out=g3[2])
        mul(self._jd, g3, out=dom)
        add(dom, self._tauj[s], out=dom)
        mul(oqp, self._hrv[s], out=t2)
        add(dom01, t2, out=dom01)
        np.abs(om, out=t3)
        mul(t3, om, out=t3)
        mul(t3, self._kfaj, out=t3)
        sub(dom, t3, out=dom)
        # q̇ = ½ q ⊗ (0, Ω):  q̇w = -qv·Ω/2,  q̇v = (qw·Ω + qv × Ω)/2
        np.copyto(e5q[0:3], qv)
        np.copyto(e5q[3:5], q12)
        mul(om, 0.5, out=e5o[0:3])
        np.copyto(e5o[3:5], e5o[0:2])
        mul(e5o[0:3], qw, out=dqv)
        mul(e5q[1:4], e5o[2:5], out=t3)
        add(dqv, t3, out=dqv)
        mul(e5q[2:5], e5o[1:4], out=t3)
        sub(dqv, t3, out=dqv)
        mul(qv, e5o[0:3], out=t3)
        add(t3[0], t3[1], out=dq0)
        add(dq0, t3[2], out=dq0)
        np.negative(dq0, out=dq0)

    # ------------------------------------------------------- post-processing
    def _normalize_quaternion(self) -> None:
        q = self._x[6:10]
        q4, nrm = self._q4, self._nrm
        np.multiply(q, q, out=q4)
        np.add(q4[0], q4[1], out=nrm)
        nrm += q4[2]
        nrm += q4[3]
        np.sqrt(nrm, out=nrm)
        lo, hi = nrm.min(), nrm.max()
        if lo > 0.0 and math.isfinite(hi):
            q /= nrm
            return
        bad = ~((nrm > 0.0) & np.isfinite(nrm))
        good = ~bad
        q[:, good] /= nrm[good]
        q[:, bad] = np.array([1.0, 0.0, 0.0, 0.0])[:, None]

    def _ground_contact(self) -> None:
        """``Plant._ground_contact`` for every vehicle at or below d = 0."""
        x, gb = self._x, self._gb
        np.less(x[2], 0.0, out=gb)
        np.logical_not(gb, out=gb)               # not (d < 0), as Plant (NaN included)
        if not gb.any():
            if self._any_on_ground:
                self._on_ground.fill(False)
                self._any_on_ground = False
            return
        self._on_ground.fill(False)
        idx = np.flatnonzero(gb)
        xs = x[:, idx]
        w = xs[13:17]
        qx, qy = xs[7], xs[8]
        lift = self._kp * (self._kp_scale * (w * np.abs(w))).sum(axis=0) \
            * (1.0 - 2.0 * (qx * qx + qy * qy))
        put = (xs[5] > 0.0) | (lift <= self._weight)
        x[2, idx] = 0.0                           # lifting off (or landing) from d = 0
        if put.any():
            self._put_on_ground(idx[put])

    def _put_on_ground(self, idx: np.ndarray) -> None:
        x = self._x
        qw, qx, qy, qz = x[6, idx], x[7, idx], x[8, idx], x[9, idx]
        half_yaw = 0.5 * np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        x[2, idx] = 0.0
        x[3:6, idx] = 0.0
        x[6, idx] = np.cos(half_yaw)
        x[7, idx] = 0.0
        x[8, idx] = 0.0
        x[9, idx] = np.sin(half_yaw)
        x[10:13, idx] = 0.0
        self._on_ground[idx] = True
        self._any_on_ground = True
