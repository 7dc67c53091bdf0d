"""The estimator's kernel (fc.estimation.ekf, .fusion) on synthetic sensor streams: its
covariance prediction against numpy's dense F·P·Fᵀ + Q, alignment, bias learning, the
innovation gate, non-finite readings, and the compiled path's bits."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fc.estimation import ekf
from fc.estimation.estimator import Estimator
from fc.estimation.fusion import reported_variance, rot
from fc.estimation.layout import (E_ACC_DT, E_ACC_F, E_BG, E_COV, E_GPS_GOOD, E_HAVE_POS,
                                  E_OUT, E_P, E_R_POS, E_RESETS, E_T, NX, Q_ABIAS_NSE,
                                  Q_ACC_NSE, Q_GBIAS_NSE, Q_GYRO_NSE)
from fc.estimation.params import pack
from fc.params import ParamStore
from sitl.sensor_models import MAG_D, MAG_E, MAG_N
from vehicle.sensor_layout import (N_SENSORS, S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX,
                                   S_GPS_HACC, S_GPS_POS, S_GPS_SACC, S_GPS_SATS, S_GPS_T,
                                   S_GPS_VACC, S_GYRO, S_MAG, S_MAG_T)
from vehicle.types import SensorSample

G = 9.80665
DT = 0.002


def reading(t, euler=(0.0, 0.0, 0.0), pos=(0.0, 0.0, -5.0), gyro_bias=(0.0, 0.0, 0.0),
            gps_pos=None, sats=10.0, hacc=0.3, sacc=0.0):
    """The sensors of a vehicle at rest at ``pos`` with attitude ``euler`` at time t: IMU now,
    barometer at 50 Hz, GPS at 5 Hz (no lag: at rest), compass at 100 Hz."""
    r = Rotation.from_euler("ZYX", euler[::-1]).as_matrix()        # R_nb
    s = [0.0] * N_SENSORS
    s[S_ACC:S_ACC + 3] = list(r.T @ (0.0, 0.0, -G))
    s[S_GYRO:S_GYRO + 3] = list(gyro_bias)
    s[S_BARO_T], s[S_BARO_ALT] = math.floor(t / 0.02 + 1e-9) * 0.02, -pos[2]
    s[S_GPS_T] = math.floor(t / 0.2 + 1e-9) * 0.2
    s[S_GPS_POS:S_GPS_POS + 3] = list(gps_pos if gps_pos is not None else pos)
    s[S_GPS_SATS], s[S_GPS_FIX] = sats, 3.0
    s[S_GPS_HACC], s[S_GPS_VACC], s[S_GPS_SACC] = hacc, hacc, sacc
    s[S_MAG_T] = math.floor(t / 0.01 + 1e-9) * 0.01
    s[S_MAG:S_MAG + 3] = list(r.T @ (MAG_N, MAG_E, MAG_D))
    return s


def run(seconds, q=None, e=None, tick=ekf.ekf_tick, t0=0.0, **kw):
    q = q if q is not None else pack(ParamStore().get, G)
    e = e if e is not None else ekf.new_work()
    for k in range(1, int(round(seconds / DT)) + 1):
        t = t0 + k * DT
        tick(e, q, reading(t, **kw), t)
    return e, q


def test_covariance_prediction_is_dense_f_p_ft_plus_q():
    rng = np.random.default_rng(2)
    e = ekf.new_work()
    e[0:4] = list(Rotation.from_euler("ZYX", (0.7, -0.2, 0.1)).as_quat()[[3, 0, 1, 2]])
    a = rng.normal(size=(NX, NX))
    p0 = a @ a.T + np.eye(NX)
    e[E_COV:E_COV + NX * NX] = list(p0.ravel())
    T = 0.01
    f_b = np.array([0.3, -0.4, -9.7])
    e[E_ACC_DT] = T
    e[E_ACC_F:E_ACC_F + 3] = list(f_b * T)
    q = pack(ParamStore().get, G)
    ekf.predict_covariance(e, q)
    r = np.array(rot(e)).reshape(3, 3)
    fn = r @ f_b
    A = np.zeros((NX, NX))
    A[0:3, 9:12] = -r
    A[3:6, 0:3] = -np.array([[0, -fn[2], fn[1]], [fn[2], 0, -fn[0]], [-fn[1], fn[0], 0]])
    A[3:6, 12:15] = -r
    A[6:9, 3:6] = np.eye(3)
    F = np.eye(NX) + A * T
    Q = np.diag([(T * q[Q_GYRO_NSE]) ** 2] * 3 + [(T * q[Q_ACC_NSE]) ** 2] * 3 + [0.0] * 3
                + [(T * q[Q_GBIAS_NSE]) ** 2] * 3 + [(T * q[Q_ABIAS_NSE]) ** 2] * 3)
    want = F @ p0 @ F.T + Q
    got = np.array(e[E_COV:E_COV + NX * NX]).reshape(NX, NX)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("euler", [(0.0, 0.0, 1.0), (0.2, -0.1, -2.5)])
def test_it_aligns_on_the_accelerometer_and_the_compass(euler):
    e, _ = run(3.0, euler=euler)
    got = e[E_OUT:E_OUT + 3]
    assert abs(got[0] - euler[0]) < 2e-3 and abs(got[1] - euler[1]) < 2e-3
    assert abs((got[2] - euler[2] + math.pi) % (2 * math.pi) - math.pi) < 5e-3
    np.testing.assert_allclose(e[E_P:E_P + 3], (0.0, 0.0, -5.0), atol=0.05)


def test_a_gyro_bias_is_learnt_and_removed_from_the_rates():
    bias = (0.01, -0.006, 0.004)                        # rad/s, about 0.6 °/s
    e, _ = run(60.0, gyro_bias=bias)
    np.testing.assert_allclose(e[E_BG:E_BG + 3], bias, atol=1.5e-3)
    assert max(abs(x) for x in e[E_OUT + 3:E_OUT + 6]) < 1.5e-3   # the rates read ~0
    assert max(abs(x) for x in e[E_OUT:E_OUT + 2]) < 5e-3         # and it stayed level


def test_a_gps_jump_beyond_the_gate_is_rejected():
    e, q = run(5.0)
    e, _ = run(1.0, q=q, e=e, t0=5.0, gps_pos=(20.0, 0.0, -5.0))
    assert e[E_R_POS] > 1.0                              # the test ratio: rejected
    assert abs(e[E_P]) < 0.05                            # the estimate did not move


def test_the_gps_is_first_used_after_10_s_of_passed_quality_checks():
    """EKF3's calcGpsGoodToAlign: 4 satellites fail EK3_GPS_CHECK; once 10 of them, 10 s
    without a failed reading before the GPS is good and gives the position."""
    e, q = run(3.0, sats=4.0)
    assert e[E_HAVE_POS] == 0.0 and e[E_GPS_GOOD] == 0.0
    e, _ = run(9.6, q=q, e=e, t0=3.0)
    assert e[E_HAVE_POS] == 0.0 and e[E_GPS_GOOD] == 0.0       # 9.6 s of passes
    e, _ = run(0.8, q=q, e=e, t0=12.6)
    assert e[E_HAVE_POS] == 1.0 and e[E_GPS_GOOD] == 1.0


def test_a_rejected_gps_resets_the_position_only_if_it_passes_its_checks():
    """After EKF3's 10 s of rejected positions the state is reset to the GPS, unless the
    GPS fails its quality checks (here a speed accuracy of 5 m/s, limit 1 m/s, for more
    than 5 s: not good): a jammed receiver does not drag the estimate away."""
    for sacc, resets in ((0.0, 1.0), (5.0, 0.0)):
        e, q = run(5.0)
        e, _ = run(12.0, q=q, e=e, t0=5.0, gps_pos=(40.0, 0.0, -5.0), sacc=sacc)
        assert e[E_GPS_GOOD] == (1.0 if sacc == 0.0 else 0.0)
        assert e[E_RESETS] == resets, sacc
        assert abs(e[E_P] - (40.0 if resets else 0.0)) < 1.0


def test_reported_accuracies_set_the_measurement_noise_as_ekf3():
    # EKF3: sq(constrain(accuracy, EK3_*_M_NSE, limit)) x gpsNoiseScaler²; 0: not reported
    assert reported_variance(0.25, 0.3, 0.5, 100.0, 1.0) == 0.25      # floored at 0.5 m
    assert reported_variance(0.25, 3.0, 0.5, 100.0, 1.0) == 9.0
    assert reported_variance(0.25, 300.0, 0.5, 100.0, 1.0) == 1.0e4   # capped at 100 m
    assert reported_variance(0.09, 0.0, 0.3, 50.0, 2.0) == pytest.approx(0.36)   # 4 sats


def test_a_non_finite_reading_is_not_used_and_the_estimate_holds():
    est = Estimator(ParamStore(), G)
    good = [reading(k * DT) for k in range(1, 500)]
    for k, s in enumerate(good, start=1):
        out = est.update(SensorSample(k * DT, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                                      sensors=tuple(s)))
    bad = list(good[-1])
    bad[S_ACC + 2] = math.nan
    held = est.update(SensorSample(500 * DT, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                                   sensors=tuple(bad)))
    assert held.pos_ned_m == out.pos_ned_m and held.euler_rad == out.euler_rad
    assert est._e[E_T] == 499 * DT                       # the bad tick was skipped


@pytest.mark.parametrize("kind", ["jit", "aot"])
def test_the_compiled_kernel_gives_the_same_bits(kind):
    """numba's JIT and the module built ahead of time (vehicle.aot), the same bits."""
    pytest.importorskip("numba")
    if kind == "jit":
        from vehicle.jit import compiled
        tick = compiled(ekf.ekf_tick)
    else:
        from aot_support import require_aot
        from fc.runtime.kernels import AOT_MODULE
        from vehicle import aot
        module = aot.load(AOT_MODULE)
        require_aot("aot" if module is not None else "jit")
        tick = module.ekf_tick
    py, q = run(4.0, euler=(0.1, 0.05, 0.8), gyro_bias=(0.002, 0.0, -0.001))
    e = np.array(ekf.new_work())
    qa = np.array(q)
    # the readings as the estimator passes them: a tuple (the module's one signature)
    for k in range(1, 2001):
        t = k * DT
        tick(e, qa, tuple(reading(t, euler=(0.1, 0.05, 0.8), gyro_bias=(0.002, 0.0, -0.001))),
             t)
    assert e.tolist() == py


@pytest.mark.parametrize("kind", ["python", "jit", "aot"])
def test_readings_as_a_list_or_an_array_fly_as_the_tuple(kind):
    """The estimator takes its readings as any sequence of N_SENSORS numbers on every
    backend (the module built ahead of time would crash on anything but a tuple: the
    estimator makes one); a wrong count is a TypeError, not a crash."""
    from vehicle import aot
    if kind != "python":
        pytest.importorskip("numba")

    def make():
        est = Estimator(ParamStore(), G)
        if kind == "jit":
            with aot.jit_only():
                est.load_compiled()
        elif kind == "aot":
            from aot_support import require_aot
            from fc.runtime.kernels import AOT_MODULE
            module = aot.load(AOT_MODULE)
            require_aot("aot" if module is not None else "jit")
            est.load_compiled(module.ekf_tick)
        est.use_compiled()
        return est
    outs = []
    for as_type in (tuple, list, np.array):
        est = make()
        for k in range(1, 300):
            out = est.update(SensorSample(k * DT, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                                          (0.0,) * 3, sensors=as_type(reading(k * DT))))
        outs.append([float(v).hex() for v in (*out.pos_ned_m, *out.vel_ned_m_s, *out.euler_rad,
                                               *out.gyro_b_rad_s, *out.accel_b_m_s2)])
    assert outs[0] == outs[1] == outs[2]
    with pytest.raises(TypeError, match="sensor readings"):
        est.update(SensorSample(1.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                                sensors=tuple(reading(1.0))[:-1]))
