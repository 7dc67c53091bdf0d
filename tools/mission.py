#!/usr/bin/env python3
"""Mission runner: upload / download / clear / fly a mission over MAVLink, as a GCS does.

Works unchanged against this emulator (``fc-sim`` sends to udpout:127.0.0.1:14550, so
listen with ``--connect udpin:127.0.0.1:14550``) and a real ArduCopter (``udpin:...``,
``udpout:...``, ``tcp:host:port``, ``/dev/ttyUSB0 --baud 57600``); what that takes
(heartbeats, stream requests, retries while the vehicle boots or is not armable) is in
mavlink_link.py, and how ArduCopter reports progress in :class:`Progress`.

    python tools/mission.py upload examples/square.plan --connect udpin:127.0.0.1:14550
    python tools/mission.py download got.plan --connect udpin:127.0.0.1:14550
    python tools/mission.py clear --connect udpin:127.0.0.1:14550
    python tools/mission.py fly examples/square.plan --connect udpin:127.0.0.1:14550 --plot sq.png
    python tools/mission.py demo --speedup 5        # starts its own fc-sim

Files: QGroundControl ``.plan`` or ``QGC WPL 110`` ``.waypoints`` (see mission_files.py).
A download, and the check of an upload against the plan, go through
``mission_stored.ardupilot_stored``: the mission as ArduCopter keeps it, whatever the vehicle.
"""
from __future__ import annotations

import os

# pymavlink chooses the wire version (MAVLink 1 or 2 message classes) from MAVLINK20 at
# import time; MAVLink 2 is needed for mission_type and is what fc-sim and ArduPilot speak.
os.environ["MAVLINK20"] = "1"

import math  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import click  # noqa: E402
import numpy as np  # noqa: E402
import pymap3d  # noqa: E402
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mission_files as mf  # noqa: E402
import mission_stored as ms  # noqa: E402
from mavlink_link import (Link, MissionError, _fields, clear, cmd_result_name,  # noqa: E402,F401
                          download, result_name, upload)

ml = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[1]
MAV_CMD_NAV_LAST = 95          # MAV_CMD ids below this are NAV commands (MAVLink convention)
ON_GROUND_ENDINGS = (ml.MAV_CMD_NAV_LAND, ml.MAV_CMD_NAV_RETURN_TO_LAUNCH)


# ---------------------------------------------------------------------------
# Mission geometry: expected order (DO_JUMPs unrolled), planned polyline, cross-track
# ---------------------------------------------------------------------------
def is_nav(it: mf.Item) -> bool:
    return it.command < MAV_CMD_NAV_LAST


def flown_sequence(items: list[mf.Item], max_steps: int = 10000) -> list[int]:
    """Seqs of the items (NAV and DO, not the DO_JUMPs) in the order the vehicle runs them
    (ArduPilot DO_JUMP semantics: param1 = target seq, param2 = number of jumps; -1 =
    forever, here cut at max_steps)."""
    left: dict[int, int] = {}
    out: list[int] = []
    seq, steps = 1, 0
    while 1 <= seq < len(items) and steps < max_steps:
        steps += 1
        it = items[seq]
        if it.command == ml.MAV_CMD_DO_JUMP:
            n = left.setdefault(seq, int(it.param2))
            if n != 0 and 1 <= int(it.param1) < len(items):
                if n > 0:
                    left[seq] = n - 1
                seq = int(it.param1)
                continue
        else:
            out.append(seq)
        seq += 1
    return out


def expected_sequence(items: list[mf.Item], max_steps: int = 10000) -> list[int]:
    """Seqs of the NAV items in the order the vehicle flies them (DO_JUMPs unrolled)."""
    return [s for s in flown_sequence(items, max_steps) if is_nav(items[s])]


def ne_of(lat: float, lon: float, origin) -> tuple[float, float]:
    n, e, _ = pymap3d.geodetic2ned(lat, lon, origin[2], origin[0], origin[1], origin[2])
    return float(n), float(e)


def planned_points(items, order, origin, start_ne=(0.0, 0.0)) -> list[tuple[int, float, float]]:
    """(seq, north, east) of the planned path; items without a position stay where they are,
    RTL returns to home (the origin)."""
    pts = [(0, *start_ne)]
    for seq in order:
        it = items[seq]
        if it.command == ml.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            pts.append((seq, 0.0, 0.0))
        elif it.has_position:
            pts.append((seq, *ne_of(it.lat, it.lon, origin)))
        else:
            pts.append((seq, pts[-1][1], pts[-1][2]))
    return pts


def cross_track(track_ne: np.ndarray, poly_ne: np.ndarray) -> np.ndarray:
    """Horizontal distance (m) of every point to the nearest segment of the polyline."""
    if len(track_ne) == 0:
        return np.zeros(0)
    if len(poly_ne) == 1:
        return np.hypot(*(track_ne - poly_ne[0]).T)
    a, b = poly_ne[:-1], poly_ne[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    p = track_ne[:, None, :]
    t = np.clip(((p - a) * ab).sum(axis=2) / L2, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.sqrt(((p - closest) ** 2).sum(axis=2)).min(axis=1)


# ---------------------------------------------------------------------------
# Progress: ArduCopter's reporting rules (ArduCopter/mode_auto.cpp, GCS_Common.cpp)
# ---------------------------------------------------------------------------
class Progress:
    """Which NAV items of a mission are done, from what an ArduCopter reports:

    * MISSION_ITEM_REACHED is one pending report per link: when two items complete in
      one loop (a TAKEOFF and the DO_CHANGE_SPEED after it) only the later seq is sent,
      so a report of seq s means that every item run before s is done too ("implied");
    * a final NAV_LAND is never reported: the vehicle disarms on touchdown and the
      mission restarts while disarmed (MISSION_CURRENT shows 1 again, or 0), so a disarm
      after the final LAND started completes it ("landed"); the same for a final RTL,
      which ArduCopter reports once landed, in case that report is lost;
    * the final item has started when every NAV item before it is done, or when
      MISSION_CURRENT shows it while armed.
    """

    def __init__(self, items: list[mf.Item]):
        self.items = items
        self.flow = flown_sequence(items)
        self.order = [s for s in self.flow if is_nav(items[s])]
        self.final = self.order[-1] if self.order else None
        self.pos = 0                                   # flow[pos]: the next item to complete
        self.done: list[tuple[int, float, str]] = []   # NAV (seq, t, reported|implied|landed)
        self.final_started = False
        self._last: tuple[int, float] | None = None

    @property
    def complete(self) -> bool:
        return len(self.done) >= len(self.order)

    @property
    def ends_on_ground(self) -> bool:
        return self.final is not None and self.items[self.final].command in ON_GROUND_ENDINGS

    def reached(self, seq: int, t: float) -> list[tuple[int, str]]:
        """A MISSION_ITEM_REACHED(seq) at time t: the items it completes, (seq, how)."""
        if self._last and self._last[0] == seq and t - self._last[1] <= 0.5:
            return []                                  # the same report twice
        self._last = (seq, t)
        try:
            k = self.flow.index(seq, self.pos)
        except ValueError:
            return []                                  # stale, or not one of ours
        new = []
        for j in range(self.pos, k + 1):
            s, how = self.flow[j], "reported" if j == k else "implied"
            if is_nav(self.items[s]):
                self.done.append((s, t, how))
            if is_nav(self.items[s]) or j == k:
                new.append((s, how))
        self.pos = k + 1
        self.final_started |= len(self.done) >= len(self.order) - 1
        return new

    def current(self, seq: int, armed: bool) -> None:
        """A MISSION_CURRENT(seq); after a disarm it shows the restarted mission: ignored."""
        if armed and seq == self.final and (self.order.count(seq) == 1 or
                                            len(self.done) >= len(self.order) - 1):
            self.final_started = True

    def disarmed(self, t: float) -> bool:
        """The vehicle disarmed at t: True when that completes the mission."""
        if self.complete:
            return True
        if self.ends_on_ground and self.final_started and \
                len(self.done) == len(self.order) - 1:
            self.done.append((self.final, t, "landed"))
            self.pos = len(self.flow)
            return True
        return False


# ---------------------------------------------------------------------------
# Fly
# ---------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
def connect_options(f):
    f = click.option("--baud", type=int, default=57600, show_default=True,
                     help="Serial baud rate (serial ports only).")(f)
    f = click.option("--connect", "url", required=True, metavar="URL",
                     help="pymavlink connection: udpin:127.0.0.1:14550, udpout:HOST:PORT, "
                          "tcp:HOST:PORT, /dev/ttyUSB0.")(f)
    f = click.option("--wait", "wait_s", type=float, default=15.0, show_default=True,
                     help="Seconds to wait for the vehicle's heartbeat.")(f)
    return f


def open_link(url: str, baud: int, wait_s: float) -> Link:
    try:
        link = Link(url, baud)
    except (OSError, ValueError) as exc:
        raise MissionError(f"cannot open {url}: {exc}") from None
    link.wait_vehicle(wait_s)
    click.echo(f"vehicle {link.target_system}/{link.target_component} on {url}, "
               f"mode {link.mode}")
    return link


def load(path) -> list[mf.Item]:
    try:
        return mf.read_mission(path)
    except (OSError, mf.MissionFileError) as exc:
        raise MissionError(str(exc)) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def cli():
    """Upload, download, clear and fly missions over MAVLink (fc-sim or a real ArduCopter)."""


@cli.command("upload")
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@connect_options
@click.option("--verify/--no-verify", default=True, show_default=True,
              help="Download the mission back and compare it with FILE, both as ArduCopter "
                   "stores them (mission_stored.ardupilot_stored).")
def upload_cmd(file, url, baud, wait_s, verify):
    """Upload a .plan or .waypoints FILE."""
    items = load(file)
    link = open_link(url, baud, wait_s)
    try:
        res = upload(link, items)
        diff = ms.mission_diff(items, download(link)) \
            if verify and res == ml.MAV_MISSION_ACCEPTED else []
    finally:
        link.close()
    if res != ml.MAV_MISSION_ACCEPTED:
        raise MissionError(f"upload of {len(items)} items refused: {result_name(res)}")
    click.echo(f"uploaded {len(items)} items (home + {len(items) - 1}): {result_name(res)}")
    if diff:
        raise MissionError("the vehicle holds another mission than FILE:\n  " + "\n  ".join(diff))
    if verify:
        click.echo("verified: the vehicle's mission is FILE as ArduCopter stores it")


@cli.command("download")
@click.argument("out", type=click.Path(dir_okay=False))
@connect_options
def download_cmd(out, url, baud, wait_s):
    """Download the vehicle's mission to OUT (.plan, else .waypoints), as ArduCopter stores
    it whatever the vehicle (mission_stored.ardupilot_stored: item 0 = home, frames 0/3,
    params that are not stored 0)."""
    link = open_link(url, baud, wait_s)
    try:
        items = download(link)
    finally:
        link.close()
    if not items:
        raise MissionError("the vehicle has no mission (count 0); nothing written")
    try:
        items = ms.ardupilot_stored(items, from_vehicle=True)
    except mf.MissionFileError as exc:
        raise MissionError(f"download: {exc}") from None
    mf.write_mission(out, items)
    click.echo(f"downloaded {len(items)} items (home + {len(items) - 1}) to {out}")


@cli.command("clear")
@connect_options
def clear_cmd(url, baud, wait_s):
    """Clear the vehicle's mission (MISSION_CLEAR_ALL)."""
    link = open_link(url, baud, wait_s)
    try:
        res = clear(link)
    finally:
        link.close()
    if res != ml.MAV_MISSION_ACCEPTED:
        raise MissionError(f"clear refused: {result_name(res)}")
    click.echo(f"cleared: {result_name(res)}")


def _fly_and_report(link, file, alt_takeoff, timeout, plot, rtl_at_end,
                    arm_timeout=120.0) -> FlightReport:
    items = load(file)
    rep = fly(link, items, alt_takeoff, timeout, rtl_at_end, arm_timeout=arm_timeout)
    click.echo("")
    for line in rep.summary_lines(items):
        click.echo(line)
    if plot:
        write_plot(plot, rep, Path(file).stem)
        click.echo(f"plot: {plot}")
    return rep


@cli.command("fly")
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@connect_options
@click.option("--alt-takeoff", type=click.FloatRange(0.5, 100), default=10.0, show_default=True,
              help="GUIDED take-off altitude (m) when the mission does not start with TAKEOFF.")
@click.option("--timeout", type=float, default=300.0, show_default=True, help="Wall seconds.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None, help="Write a PNG.")
@click.option("--no-rtl", is_flag=True, help="Do not command RTL at the end / on timeout.")
@click.option("--arm-timeout", type=float, default=120.0, show_default=True,
              help="Wall seconds to retry GUIDED and arming while the vehicle is not ready "
                   "(an ArduCopter SITL needs ~40 s of simulated time after boot).")
def fly_cmd(file, url, baud, wait_s, alt_takeoff, timeout, plot, no_rtl, arm_timeout):
    """Upload FILE, arm, fly it in AUTO, show progress, summarise (and plot)."""
    link = open_link(url, baud, wait_s)
    try:
        rep = _fly_and_report(link, file, alt_takeoff, timeout, plot, not no_rtl, arm_timeout)
    finally:
        link.close()
    if not rep.complete:
        sys.exit(1)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_process(proc: subprocess.Popen, wait_s: float = 5.0) -> None:
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(wait_s)


@cli.command("demo")
@click.option("--speedup", type=click.FloatRange(0.1, 100), default=5.0, show_default=True,
              help="fc-sim's --speedup.")
@click.option("--plot", type=click.Path(dir_okay=False), default="demo_square.png",
              show_default=True)
@click.option("--timeout", type=float, default=180.0, show_default=True, help="Wall seconds.")
@click.option("--mission", "file", type=click.Path(exists=True, dir_okay=False),
              default=str(ROOT / "examples" / "square.plan"), show_default=True)
def demo_cmd(speedup, plot, timeout, file):
    """Start fc-sim, fly examples/square.plan on it, summarise, plot, stop fc-sim."""
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    cmd = [sys.executable, "-m", "fcsim.cli", "--speedup", f"{speedup:g}",
           "--gcs", f"udpout:127.0.0.1:{port}"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    click.echo(f"starting: {' '.join(cmd)}")
    with tempfile.TemporaryFile(mode="w+") as out:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT)
        click.echo(f"fc-sim pid {proc.pid}; GCS link {url}")
        rep = None
        try:
            link = Link(url)
            try:
                deadline = time.monotonic() + 30.0
                while True:
                    if proc.poll() is not None:
                        raise MissionError(f"fc-sim exited with {proc.returncode}")
                    try:
                        link.wait_vehicle(2.0)
                        break
                    except MissionError:
                        if time.monotonic() > deadline:
                            raise
                click.echo(f"vehicle {link.target_system} up, mode {link.mode}")
                rep = _fly_and_report(link, file, 10.0, timeout, plot, True)
            finally:
                link.close()
        except MissionError:
            out.seek(0)
            tail = out.read().splitlines()[-15:]
            if tail:
                click.echo("fc-sim output (last lines):\n  " + "\n  ".join(tail), err=True)
            raise
        finally:
            stop_process(proc)
            click.echo(f"fc-sim stopped (exit {proc.returncode})")
    if rep is None or not rep.complete:
        sys.exit(1)


if __name__ == "__main__":
    cli()
