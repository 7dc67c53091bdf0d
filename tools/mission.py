#!/usr/bin/env python3
"""Mission runner: upload / download / clear / fly a mission over MAVLink, as a GCS does.

Works unchanged against this emulator (``fc-sim`` sends to udpout:127.0.0.1:14550, so
listen with ``--connect udpin:127.0.0.1:14550``) and a real ArduCopter (``udpin:...``,
``udpout:...``, ``tcp:host:port``, ``/dev/ttyUSB0 --baud 57600``); what that takes
(heartbeats, stream requests, retries while the vehicle boots or is not armable) is in
mavlink_link.py, how ArduCopter reports progress in mission_progress.py (:class:`Progress`),
and the flight itself in mission_fly.py.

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

import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import click  # noqa: E402
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mission_files as mf  # noqa: E402
import mission_stored as ms  # noqa: E402
from mavlink_link import Link, MissionError, clear, download, result_name, upload  # noqa: E402
from mission_fly import FlightReport, fly, write_plot  # noqa: E402

ml = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[1]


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
