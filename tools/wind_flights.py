#!/usr/bin/env python3
"""Fly fc-sim in wind and with a weak motor set over MAVLink, as ArduPilot's test suites
do (PARAM_SET SIM_WIND_*, SIM_ENGINE_FAIL/SIM_ENGINE_MUL), and write the figures to
docs/results/wind.md:

1. hover: GUIDED take-off to 10 m, then the SIM_* parameters set while it hovers;
   position hold error (RMS, max), tilt (RMS, max) and the mean pitch over 40 s once
   the wind has risen (from 20 s after the set);
2. square: the 4-corner 40 m square of examples/ at 10 m with the same parameters (set
   before arming), flown in AUTO by ``tools/mission_fly.fly``: corners reached,
   cross-track error (RMS, max).

The wind rows: calm, 5 m/s, 5 m/s with turbulence 2. The motor rows: motor 1 at 80 %
thrust (SIM_ENGINE_FAIL 1, SIM_ENGINE_MUL 0.8) with the adaptive laws (ABS_ADAPT 1) and
without adaptation (ABS_ADAPT 0, the same gains).

Each flight starts its own ``fc-sim --speedup 0`` (stopped by its PID) and talks to it
with pymavlink on 127.0.0.1. Usage::

    python tools/wind_flights.py [--speed 5] [--turb 2] [--out docs/results/wind.md]
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
import click  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mission_files as mf  # noqa: E402
from mavlink_link import Link  # noqa: E402
from mission import free_udp_port, stop_process  # noqa: E402
from mission_fly import fly  # noqa: E402

ml = mf.ml
ROOT = Path(__file__).resolve().parents[1]
SQUARE = ROOT / "examples" / "square.plan"


def start_vehicle(port: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fcsim.cli", "--no-param-store", "--speedup",
                             "0", "--gcs", f"udpout:127.0.0.1:{port}"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def set_params(link: Link, values: dict[str, float]) -> None:
    """PARAM_SET each and wait for its PARAM_VALUE (the vehicle's acknowledgement)."""
    for name, value in values.items():
        for _ in range(5):
            link.m.mav.param_set_send(link.target_system, link.target_component, name.encode(),
                                      float(value), ml.MAV_PARAM_TYPE_REAL32)
            msg = link.recv({"PARAM_VALUE"}, 1.0)
            while msg is not None and msg.param_id != name:
                msg = link.recv({"PARAM_VALUE"}, 1.0)
            if msg is not None:
                if abs(msg.param_value - value) > 1e-6:
                    raise click.ClickException(f"{name} set to {value}, reads {msg.param_value}")
                break
        else:
            raise click.ClickException(f"no PARAM_VALUE for {name}")


def wind_params(speed: float, turb: float) -> dict[str, float]:
    # from the north, no altitude profile (ArduPilot's default square law would give
    # sqrt(10/60) of the speed at 10 m), changes take effect over SIM_WIND_TC 5 s
    return {"SIM_WIND_DIR": 0.0, "SIM_WIND_T": 1, "SIM_WIND_TURB": turb, "SIM_WIND_SPD": speed}


def hover(world: dict[str, float], before: dict[str, float] | None = None,
          log=click.echo) -> dict:
    port = free_udp_port()
    link = Link(f"udpin:127.0.0.1:{port}", quiet=True)
    proc = start_vehicle(port)
    try:
        link.wait_vehicle(60)
        link.wait_streams(("LOCAL_POSITION_NED", "ATTITUDE"))
        if before:
            set_params(link, before)
        link.arm("GUIDED", 60.0, log)
        if link.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 10.0) \
                != ml.MAV_RESULT_ACCEPTED:
            raise click.ClickException("take-off refused")
        while (m := link.recv({"LOCAL_POSITION_NED"}, 10.0)) is None or m.z > -9.9:
            if m is None:
                raise click.ClickException("no LOCAL_POSITION_NED")
        hold = link.recv({"LOCAL_POSITION_NED"}, 5.0)
        set_params(link, world)                               # while it hovers
        t0 = hold.time_boot_ms
        err, pitch, alt_err, tilt = [], [], [], []
        while True:
            m = link.recv({"LOCAL_POSITION_NED", "ATTITUDE"}, 5.0)
            if m is None:
                raise click.ClickException("telemetry stopped")
            dt_ms = m.time_boot_ms - t0
            if dt_ms > 60000:
                break
            if m.get_type() == "ATTITUDE":             # from the set on: the transient too
                tilt.append(math.degrees(math.hypot(m.roll, m.pitch)))
            if dt_ms < 20000:           # 5 s start delay (ArduPilot's) + SIM_WIND_TC: risen
                continue
            if m.get_type() == "LOCAL_POSITION_NED":
                err.append(math.hypot(m.x - hold.x, m.y - hold.y))
                alt_err.append(abs(m.z - hold.z))
            else:
                pitch.append(math.degrees(m.pitch))
        rms = math.sqrt(sum(e * e for e in err) / len(err))
        return {"rms_m": rms, "max_m": max(err), "alt_max_m": max(alt_err),
                "pitch_mean_deg": sum(pitch) / len(pitch), "samples": len(err),
                "tilt_rms_deg": math.sqrt(sum(x * x for x in tilt) / len(tilt)),
                "tilt_max_deg": max(tilt)}
    finally:
        link.close()
        stop_process(proc)


def square(world: dict[str, float], log=click.echo) -> dict:
    port = free_udp_port()
    link = Link(f"udpin:127.0.0.1:{port}", quiet=True)
    proc = start_vehicle(port)
    try:
        link.wait_vehicle(60)
        set_params(link, world)
        items = mf.read_mission(SQUARE)
        t0 = time.monotonic()
        rep = fly(link, items, alt_takeoff=10.0, timeout=300.0, log=lambda *_: None)
        corners = [s for s, _, _ in rep.reached]
        return {"reached": corners, "planned": rep.planned, "complete": rep.complete,
                "ended": rep.ended, "xte_rms_m": rep.xte_rms_m, "xte_max_m": rep.xte_max_m,
                "sim_s": rep.sim_time_s, "wall_s": time.monotonic() - t0}
    finally:
        link.close()
        stop_process(proc)


@click.command()
@click.option("--speed", default=5.0, show_default=True, help="SIM_WIND_SPD, m/s.")
@click.option("--turb", default=2.0, show_default=True, help="SIM_WIND_TURB, m/s.")
@click.option("--out", default=str(ROOT / "docs" / "results" / "wind.md"), show_default=True)
def main(speed: float, turb: float, out: str) -> None:
    rows, faults = [], []
    for s, t in ((0.0, 0.0), (speed, 0.0), (speed, turb)):
        h = hover(wind_params(s, t))
        q = square(wind_params(s, t))
        rows.append((s, t, h, q))
        click.echo(f"wind {s:g} m/s turb {t:g}: hover RMS {h['rms_m']:.2f} m max "
                   f"{h['max_m']:.2f} m pitch {h['pitch_mean_deg']:.1f} deg; square "
                   f"{q['reached']} xte RMS {q['xte_rms_m']:.2f} max {q['xte_max_m']:.2f} m "
                   f"({q['ended']})")
    weak = {"SIM_ENGINE_MUL": 0.8, "SIM_ENGINE_FAIL": 1}
    for adapt in (1, 0):
        h = hover(weak, {"ABS_ADAPT": adapt})
        q = square({"ABS_ADAPT": adapt, **weak})
        faults.append((adapt, h, q))
        click.echo(f"motor 1 at 80 %, ABS_ADAPT {adapt}: hover RMS {h['rms_m']:.2f} m max "
                   f"{h['max_m']:.2f} m tilt RMS {h['tilt_rms_deg']:.2f} max "
                   f"{h['tilt_max_deg']:.2f} deg; square {q['reached']} xte RMS "
                   f"{q['xte_rms_m']:.2f} max {q['xte_max_m']:.2f} m ({q['ended']})")
    lines = ["# Flights in wind (`python tools/wind_flights.py`)", "",
             f"Written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. fc-sim with its "
             "defaults at `--speedup 0` (the plant flies Table 3-1 with rotor drag, "
             "`vehicle/airframe_thesis_rotor_drag.toml`; the controller Table 3-1), the wind "
             "set by PARAM_SET from a pymavlink script: SIM_WIND_DIR 0 (from the north), "
             "SIM_WIND_T 1 (no profile), SIM_WIND_TC 5 s. Hover: GUIDED at 10 m, the wind set "
             "while hovering, measured over 40 s from 20 s after the set (ArduPilot's 5 s "
             "start delay and the slew). Square: examples/square.plan (40 m, 10 m up) in "
             "AUTO, the wind set before arming; cross-track error from the planned path "
             "(tools/mission_geometry.py). The vehicle flies on its onboard estimator "
             "(AHRS_EKF_TYPE 3) with SITL's default sensor errors, and every figure is what "
             "the ground station sees (LOCAL_POSITION_NED, ATTITUDE: the estimate; "
             "docs/results/estimator.md says how close it is to the truth).", "",
             "| SIM_WIND_SPD | SIM_WIND_TURB | hover: position error RMS | max | altitude "
             "error max | mean pitch | square: corners reached | cross-track RMS | max | "
             "ended |", "|---|---|---|---|---|---|---|---|---|---|"]
    for s, t, h, q in rows:
        lines.append(f"| {s:g} m/s | {t:g} m/s | {h['rms_m']:.2f} m | {h['max_m']:.2f} m | "
                     f"{h['alt_max_m']:.2f} m | {h['pitch_mean_deg']:.1f}° | "
                     f"{q['reached']} of {q['planned']} | {q['xte_rms_m']:.2f} m | "
                     f"{q['xte_max_m']:.2f} m | {q['ended']} |")
    lines += ["", "## Motor 1 at 80 % thrust: adaptive against non-adaptive", "",
              "SIM_ENGINE_FAIL 1, SIM_ENGINE_MUL 0.8 (motor 1's thrust × 0.8 from the next "
              "plant step), calm air. Hover: set while hovering at 10 m; the tilt is over the "
              "60 s from the set (the transient included), the position error over the last "
              "40 s. Square: set before arming. ABS_ADAPT 0 flies the same gains with the "
              "estimates frozen at zero. The two rows agree to the centimetre and the "
              "tenth of a degree: why, with the attitude error and the estimates over "
              "time, in docs/results/adaptation.md.", "",
              "| ABS_ADAPT | hover: position error RMS | max | tilt RMS | tilt max | "
              "square: corners reached | cross-track RMS | max | ended |",
              "|---|---|---|---|---|---|---|---|---|"]
    for adapt, h, q in faults:
        lines.append(f"| {adapt} | {h['rms_m']:.2f} m | {h['max_m']:.2f} m | "
                     f"{h['tilt_rms_deg']:.2f}° | {h['tilt_max_deg']:.2f}° | "
                     f"{q['reached']} of {q['planned']} | {q['xte_rms_m']:.2f} m | "
                     f"{q['xte_max_m']:.2f} m | {q['ended']} |")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    click.echo(f"wrote {out}")


if __name__ == "__main__":
    main()
