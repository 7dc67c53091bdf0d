#!/usr/bin/env python3
"""The onboard estimator's figures (docs/results/estimator.md), from closed-loop flights of
the flight controller on it (``fcsim.estimator_flights``, in process, compiled):

1. accuracy: the box mission (take-off, four legs at 5 and 8 m with turns, back over
   home; ~38 s) with the default sensor errors (ArduPilot SITL's), then with larger ones
   (gyro 5 °/s, accelerometer 1 m/s², baro 0.5 m, GPS velocity 0.2 m/s, compass 20 mG,
   wind 3 m/s gusting 1): RMS and 99th percentile of the attitude, velocity and position
   errors of the estimate against the truth, and a plot of them;
2. GPS off (SIM_GPS1_ENABLE 0) 8 s into a 5 m hover: when the EKF failsafe switched to
   LAND, the drift, the touchdown;
3. a 20 m GPS glitch (SIM_GPS1_GLTCH_X) for 6 s: the largest excursion, the texts;
4. GPS jamming (SIM_GPS1_JAM 1) for 20 s of a hover: the failsafe, the drift, the texts;
5. barometer failure (SIM_BARO_DISABLE 1): the height held on GPS;
6. the estimator's cost per tick (compiled) on a stream with every reading at its rate.

Usage::

    python tools/estimator_flights.py [--out docs/results/estimator.md]
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import click
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from fc.commands import FlightMode  # noqa: E402
from fcsim.estimator_flights import (MISSION, MODE, arm_when_ready, fly,  # noqa: E402
                                     set_param)

NOISY = dict(SIM_GYR1_RND=5.0, SIM_ACC1_RND=1.0, SIM_BARO_RND=0.5, SIM_GPS1_VERR_X=0.2,
             SIM_GPS1_VERR_Y=0.2, SIM_GPS1_VERR_Z=0.2, SIM_MAG_RND=20.0, SIM_WIND_SPD=3.0,
             SIM_WIND_TURB=1.0)
GLITCH_DEG = 20.0 / (math.pi / 180.0 * 6378137.0)


def stats(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.sqrt((x ** 2).mean(0)), np.percentile(np.abs(x), 99, axis=0)


def accuracy(label: str, params: dict, plot_to: Path | None) -> list[str]:
    f = fly(MISSION, 38.0, seed=1, backend="numba", **params)
    dp, dv, de = f.errors(3.0)
    rows = []
    for name, x, unit, k in (("attitude (roll, pitch, yaw)", de, "deg", 180 / math.pi),
                             ("velocity (N, E, D)", dv, "m/s", 1.0),
                             ("position (N, E, D)", dp, "m", 1.0)):
        rms, p99 = stats(x * k)
        rows.append(f"| {label} | {name} | {', '.join(f'{v:.3f}' for v in rms)} | "
                    f"{', '.join(f'{v:.3f}' for v in p99)} | {unit} |")
    if plot_to is not None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        t = np.array([r[0] for r in f.rows if r[0] >= 3.0])
        fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, (x, unit, k) in enumerate(((de, "deg", 180 / math.pi), (dv, "m/s", 1.0),
                                          (dp, "m", 1.0))):
            for j, axis in enumerate("xyz" if i else ("roll", "pitch", "yaw")):
                ax[i].plot(t, x[:, j] * k, lw=0.8, label=axis if i == 0 else "NED"[j])
            ax[i].set_ylabel(f"{('attitude', 'velocity', 'position')[i]} error, {unit}")
            ax[i].legend(loc="upper right", fontsize=8, ncol=3)
            ax[i].grid(alpha=0.3)
        ax[2].set_xlabel("simulated time, s")
        fig.suptitle(f"estimate - truth, the box mission, {label}")
        fig.tight_layout()
        fig.savefig(plot_to, dpi=90)
        plt.close(fig)
    return rows


def faults() -> list[str]:
    out = []
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_GPS1_ENABLE", 0))], 45.0)
    t_land = next((r[0] for r in f.rows if r[0] > 10.0 and r[MODE] == FlightMode.LAND), None)
    drift = max(math.hypot(r[1], r[2]) for r in f.rows)
    texts = [f"{t:.1f} s {x!r}" for t, x in f.pilot.text_times if t > 9.0]
    out.append(f"| GPS off at 10 s in a 5 m GUIDED hover | LAND at {t_land:.1f} s; largest "
               f"horizontal distance from home {drift:.2f} m; disarmed "
               f"{not f.fc.commander.armed}, on the ground at {-f.rows[-1][3]:.2f} m | "
               f"{'; '.join(texts)} |")
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_GPS1_GLTCH_X", GLITCH_DEG)),
             (16.0, set_param("SIM_GPS1_GLTCH_X", 0.0))], 24.0)
    worst = max(math.hypot(r[1], r[2]) for r in f.rows if r[0] > 10.0)
    texts = [f"{t:.1f} s {x!r}" for t, x in f.pilot.text_times if t > 9.0]
    out.append(f"| GPS glitch 20 m north (SIM_GPS1_GLTCH_X {GLITCH_DEG:.7f}) from 10 to 16 s "
               f"| largest true horizontal excursion {worst:.2f} m; position resets "
               f"{f.fc.estimator.status().resets}; mode {f.fc.commander.mode.name} | "
               f"{'; '.join(texts)} |")
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_GPS1_JAM", 1)),
             (30.0, set_param("SIM_GPS1_JAM", 0))], 40.0)
    t_land = next((r[0] for r in f.rows if r[0] > 10.0 and r[MODE] == FlightMode.LAND), None)
    drift = max(math.hypot(r[1], r[2]) for r in f.rows)
    texts = [f"{t:.1f} s {x!r}" for t, x in f.pilot.text_times if t > 9.0]
    glitches = sum(1 for x in texts if "GPS Glitch" in x)
    texts = [x for x in texts if "Glitch" not in x]
    out.append(f"| GPS jamming (SIM_GPS1_JAM 1) from 10 to 30 s in a 5 m GUIDED hover | LAND "
               f"at {t_land:.1f} s; largest horizontal distance from home {drift:.2f} m; "
               f"position resets {f.fc.estimator.status().resets}; disarmed "
               f"{not f.fc.commander.armed}, on the ground at {-f.rows[-1][3]:.2f} m | "
               f"'GPS Glitch or Compass error' / 'Glitch cleared' {glitches} times (as the "
               f"jammed readings pass and fail the gate); {'; '.join(texts)} |")
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_BARO_DISABLE", 1))], 40.0)
    alt = np.array([-r[3] for r in f.rows if r[0] > 12.0])
    texts = [f"{t:.1f} s {x!r}" for t, x in f.pilot.text_times if t > 9.0]
    out.append(f"| barometer off at 10 s (SIM_BARO_DISABLE 1), 30 s more | true altitude "
               f"{alt.min():.2f} .. {alt.max():.2f} m (target 5), mode "
               f"{f.fc.commander.mode.name}, armed {f.fc.commander.armed} | "
               f"{'; '.join(texts)} |")
    return out


def cost_per_tick() -> str:
    """µs per ekf_tick (compiled) over a hover's stream: every reading at its rate."""
    from fc.estimation import ekf
    from fc.estimation.params import pack
    from fc.params import ParamStore
    from vehicle.jit import compiled
    from vehicle.sensor_layout import (N_SENSORS, S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX,
                                       S_GPS_HACC, S_GPS_POS, S_GPS_SATS, S_GPS_T, S_GPS_VACC,
                                       S_MAG, S_MAG_T)
    tick = compiled(ekf.ekf_tick)
    q = np.array(pack(ParamStore().get, 9.81))
    # a synthetic hover stream: level, at rest, every reading new at its rate
    sensors = []
    for k in range(5000):
        t = (k + 1) * 0.002
        s = np.zeros(N_SENSORS)
        s[S_ACC + 2] = -9.81
        s[S_BARO_T], s[S_BARO_ALT] = t - (t % 0.02), 5.0
        s[S_GPS_T], s[S_GPS_SATS], s[S_GPS_FIX] = t - (t % 0.2), 10.0, 3.0
        s[S_GPS_POS + 2] = -5.0
        s[S_GPS_HACC] = s[S_GPS_VACC] = 0.3
        s[S_MAG_T], s[S_MAG] = t - (t % 0.01), 0.2
        sensors.append((t, s))
    best = math.inf
    for _ in range(3):
        e = np.array(ekf.new_work())
        t0 = time.perf_counter()
        for t, s in sensors:
            tick(e, q, s, t)
        best = min(best, (time.perf_counter() - t0) / len(sensors))
    return f"{best * 1e6:.2f} µs per tick (compiled `ekf_tick`, best of 3 × 5000 ticks)"


@click.command()
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              default=ROOT / "docs" / "results" / "estimator.md", show_default=True)
def main(out: Path) -> None:
    plot = out.with_name("estimator_errors.png")
    acc = accuracy("default sensor errors", {}, plot)
    acc += accuracy("larger errors, wind 3 m/s + gusts", NOISY, None)
    fault_rows = faults()
    cost = cost_per_tick()
    text = "\n".join([
        "# The onboard estimator in closed loop",
        "",
        "Generated by `python tools/estimator_flights.py` "
        f"({time.strftime('%Y-%m-%d')}); the filter: docs/estimator.md. The flight "
        "controller flies on the estimate (AHRS_EKF_TYPE 3, fc-sim's default) in its own "
        "loop over the in-process plant (fc-sim's default plant airframe, seed 1), 500 Hz.",
        "",
        "## Accuracy (estimate - truth, from 3 s: after the take-off command)",
        "",
        "| Sensors | Quantity | RMS | 99th percentile | Unit |",
        "|---|---|---|---|---|",
        *acc,
        "",
        f"![errors]({plot.name})",
        "",
        "## Faults set while flying",
        "",
        "| Fault | Outcome | STATUSTEXT (simulated time) |",
        "|---|---|---|",
        *fault_rows,
        "",
        "## Cost",
        "",
        f"The estimator: {cost}.",
        "",
    ])
    out.write_text(text)
    click.echo(text)


if __name__ == "__main__":
    main()
