"""Fly a mission over a ``mavlink_link.Link`` and report it (tools/mission.py ``fly`` and
``demo``): upload, GUIDED + arm, (take-off), AUTO + MISSION_START, follow until the end,
summarise (``FlightReport``) and plot (``write_plot``)."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import click
import numpy as np

import mission_files as mf
from mavlink_link import Link, MissionError, cmd_result_name, result_name, upload
from mission_geometry import cross_track, ne_of, planned_points
from mission_progress import Progress

ml = mf.ml


@dataclass
class FlightReport:
    planned: list[int]
    reached: list[tuple[int, float, str]] = field(default_factory=list)  # (seq, sim s, how)
    track: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, n, e, alt
    points: list[tuple[int, float, float]] = field(default_factory=list)
    ended: str = ""
    complete: bool = False
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    xte_max_m: float = math.nan
    xte_rms_m: float = math.nan

    def summary_lines(self, items) -> list[str]:
        nav_reached = [s for s, _, _ in self.reached]
        lines = [f"mission: {self.ended}",
                 f"waypoints reached: {len(nav_reached)} of {len(self.planned)} planned "
                 f"{nav_reached}",
                 f"planned order: {self.planned}"]
        unreported = [f"{s} ({how})" for s, _, how in self.reached if how != "reported"]
        if unreported:
            lines.append(f"done without a MISSION_ITEM_REACHED of their own: "
                         f"{', '.join(unreported)}")
        missing = sorted(set(self.planned) - set(nav_reached))
        if missing:
            lines.append(f"never reached: {missing}")
        lines.append(f"tracking error (cross-track from the planned path): max "
                     f"{self.xte_max_m:.2f} m, RMS {self.xte_rms_m:.2f} m "
                     f"({len(self.track)} samples)")
        ratio = f" ({self.sim_time_s / self.wall_time_s:.1f}x)" if self.wall_time_s > 0 else ""
        lines.append(f"flight time: {self.sim_time_s:.1f} s vehicle time (time_boot_ms), "
                     f"{self.wall_time_s:.1f} s wall{ratio}")
        return lines


def _start(link: Link, items, alt_takeoff: float, deadline: float, arm_timeout: float, log):
    """Telemetry, upload, GUIDED + arm, (take-off), AUTO + MISSION_START; (origin, start, t0)."""
    log("requesting telemetry (GLOBAL_POSITION_INT, MISSION_CURRENT, HOME_POSITION) ...")
    link.wait_streams(("GLOBAL_POSITION_INT",))
    log(f"uploading {len(items) - 1} items (+ home) ...")
    res = upload(link, items, log=log)
    if res != ml.MAV_MISSION_ACCEPTED:
        raise MissionError(f"upload refused: {result_name(res)}")
    log(f"upload: {result_name(res)}; GUIDED and arming ...")
    link.arm("GUIDED", arm_timeout, log)
    log("armed")
    link.command(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_HOME_POSITION, wait_ack=False)
    g = link.recv({"GLOBAL_POSITION_INT"}, 5.0) or link.last_gpi
    here = (g.lat / 1e7, g.lon / 1e7, g.alt / 1000.0 - g.relative_alt / 1000.0)
    if link.home is None:
        link.recv({"HOME_POSITION"}, 1.0)
    origin = link.home or here
    if items[1].command != ml.MAV_CMD_NAV_TAKEOFF:
        log(f"first item is {items[1].name}, not a take-off: GUIDED take-off to {alt_takeoff:g} m")
        r = link.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_takeoff)
        if r != ml.MAV_RESULT_ACCEPTED:
            raise MissionError(f"take-off refused: {cmd_result_name(r)}")
        while (m := link.recv({"GLOBAL_POSITION_INT"}, deadline - time.monotonic())) is None or \
                m.relative_alt / 1000.0 < 0.9 * alt_takeoff:
            if m is None:
                raise MissionError("timeout during the GUIDED take-off")
    link.set_mode("AUTO")
    r = link.command(ml.MAV_CMD_MISSION_START, 0, 0)
    if r != ml.MAV_RESULT_ACCEPTED:
        log(f"  note: MISSION_START answered {cmd_result_name(r)} (continuing in AUTO)")
    log("AUTO: mission started")
    return origin, ne_of(here[0], here[1], origin), g.time_boot_ms / 1000.0


def fly(link: Link, items: list[mf.Item], alt_takeoff: float = 10.0, timeout: float = 300.0,
        rtl_at_end: bool = True, log=click.echo, arm_timeout: float = 120.0) -> FlightReport:
    """Upload, GUIDED, arm, (take off), AUTO + MISSION_START, follow until the end, report.

    Completion follows ArduCopter's rules (:class:`Progress`); a mission that does not
    end on the ground gets an RTL after its last item (``rtl_at_end``)."""
    if len(items) < 2:
        raise MissionError("the mission has no items after the home")
    wall0 = time.monotonic()
    origin, start_ne, t_boot0 = _start(link, items, alt_takeoff, wall0 + timeout, arm_timeout,
                                       log)
    prog = Progress(items)
    rep = FlightReport(planned=prog.order)
    rep.points = planned_points(items, prog.order, origin, start_ne)
    current, rtl_sent, next_print, t_rel = None, False, time.monotonic(), 0.0
    while True:
        if time.monotonic() - wall0 > timeout:
            rep.ended = f"timeout after {timeout:g} s wall"
            if rtl_at_end and link.armed:
                why = link.request_mode("RTL", timeout=2.0)
                rep.ended += " (RTL commanded)" if why is None else f" (RTL failed: {why})"
            break
        m = link.recv({"MISSION_CURRENT", "MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT",
                       "HEARTBEAT"}, 0.2)
        t = m.get_type() if m is not None else None
        if t == "MISSION_CURRENT":
            current = m.seq if link.armed else current
            prog.current(m.seq, bool(link.armed))
        elif t == "MISSION_ITEM_REACHED":
            for seq, how in prog.reached(m.seq, t_rel):
                name = items[seq].name
                log(f"  reached item {seq} {name} at {t_rel:.1f} s" if how == "reported" else
                    f"  item {seq} {name} done at {t_rel:.1f} s (item {m.seq}'s report "
                    "stands for it: one pending MISSION_ITEM_REACHED per link)")
        elif t == "GLOBAL_POSITION_INT":
            t_rel = m.time_boot_ms / 1000.0 - t_boot0
            n, e = ne_of(m.lat / 1e7, m.lon / 1e7, origin)
            rep.track.append((t_rel, n, e, m.relative_alt / 1000.0))
        if link.armed is False:
            if prog.disarmed(t_rel):
                rep.ended, rep.complete = "complete (landed and disarmed)", True
                if prog.done[-1][2] == "landed":
                    log(f"  item {prog.final} {items[prog.final].name} done: landed and "
                        "disarmed after it started (a final LAND is never reported)")
            elif rtl_sent:
                rep.ended, rep.complete = "complete (RTL, landed and disarmed)", True
            else:
                rep.ended = (f"vehicle disarmed before the end (item {current}; "
                             f"{len(prog.done)} of {len(prog.order)} done)")
            break
        if prog.complete and not prog.ends_on_ground:
            if not rtl_at_end:
                rep.ended, rep.complete = "complete (last item reached; --no-rtl)", True
                break
            if not rtl_sent:
                log("last item reached; RTL")
                link.set_mode("RTL")
                rtl_sent = True
        if time.monotonic() >= next_print:
            next_print += 1.0
            log(_progress_line(link, items, current, t_rel))
    rep.reached = list(prog.done)
    rep.wall_time_s = time.monotonic() - wall0
    if rep.track:
        rep.sim_time_s = rep.track[-1][0]
        xte = cross_track(np.array([(n, e) for _, n, e, _ in rep.track]),
                          np.array([(n, e) for _, n, e in rep.points]))
        rep.xte_max_m = float(xte.max())
        rep.xte_rms_m = float(np.sqrt((xte ** 2).mean()))
    return rep


def _progress_line(link: Link, items, current, t_rel: float) -> str:
    g = link.last_gpi
    if g is None:
        return f"  {t_rel:6.1f} s  (no position yet)"
    dist = "   -   "
    name = "-"
    if current is not None and 0 <= current < len(items):
        it = items[current]
        name = f"{current} {it.name}"
        if it.has_position:
            n, e = ne_of(it.lat, it.lon, (g.lat / 1e7, g.lon / 1e7, g.alt / 1000.0))
            dist = f"{math.hypot(n, e):6.1f} m"
    speed = math.hypot(g.vx, g.vy) / 100.0
    return (f"  {t_rel:6.1f} s  item {name:<24} dist {dist}  alt {g.relative_alt / 1000.0:6.1f} m"
            f"  speed {speed:4.1f} m/s  {link.mode or '?'}")


def write_plot(path, rep: FlightReport, title: str = "mission") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 7))
    if rep.points:
        pe = [e for _, _, e in rep.points]
        pn = [n for _, n, _ in rep.points]
        ax.plot(pe, pn, "--", color="tab:gray", lw=1.2, label="planned path")
        seen = set()
        for seq, n, e in rep.points[1:]:
            if seq in seen:
                continue
            seen.add(seq)
            ax.plot(e, n, "s", color="tab:orange", ms=7)
            ax.annotate(str(seq), (e, n), textcoords="offset points", xytext=(6, 6))
    if rep.track:
        te = [e for _, _, e, _ in rep.track]
        tn = [n for _, n, _, _ in rep.track]
        ax.plot(te, tn, "-", color="tab:blue", lw=1.5, label="flown (GLOBAL_POSITION_INT)")
    ax.plot(0, 0, "k^", ms=9, label="home")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{title}: max cross-track {rep.xte_max_m:.2f} m, RMS {rep.xte_rms_m:.2f} m")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
