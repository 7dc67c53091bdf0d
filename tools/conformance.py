#!/usr/bin/env python3
"""Does fc-sim answer a ground station as ArduCopter does? Record and compare.

    # record a vehicle (a real ArduCopter SITL, docs/mavlink.md "Conformance"):
    python tools/conformance.py --connect tcp:127.0.0.1:5760 --record out.json
    # fly the same scenarios against fc-sim (started here, stopped by its PID) and
    # compare with the ArduCopter recording kept in the repository:
    python tools/conformance.py --fc-sim
    # or any vehicle against any recording:
    python tools/conformance.py --connect udpout:127.0.0.1:14551 --compare out.json

The scenarios (tools/conformance_scenarios.py, tools/conformance_missions.py) record
discrete observations: command results, modes, texts, the mission stored. A difference
from the recording is either listed in KNOWN_DIFFERENCES with the reason fc-sim does
otherwise (docs/mavlink.md) or it fails the comparison (exit status 1).
"""
from __future__ import annotations

import datetime
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import click

sys.path.insert(0, str(Path(__file__).resolve().parent))
import conformance_scenarios as cs  # noqa: E402
from conformance_known import KNOWN_DIFFERENCES, known_reason  # noqa: E402
from conformance_probe import Probe, ml  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "tests" / "data" / "conformance" / "arducopter-4.7.0-dev-2598e9d4.json"
HOME = (-35.363261, 149.16523, 584.0)


def vehicle_identity(p: Probe) -> dict:
    t0 = time.monotonic()
    p.command(ml.MAV_CMD_DO_SEND_BANNER)
    p.pump(1.0)
    banner = p.texts_since(t0)
    p.command(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = p.recv("AUTOPILOT_VERSION", 3.0)
    v = 0 if av is None else av.flight_sw_version
    return {"banner": banner[0] if banner else None,
            "flight_sw_version": f"{v >> 24}.{(v >> 16) & 255}.{(v >> 8) & 255}",
            "flight_custom_version": None if av is None else
            bytes(av.flight_custom_version).rstrip(b"\0").decode(errors="replace")}


def record(url: str, names, home, log=click.echo) -> dict:
    p = Probe(url)
    try:
        p.wait_vehicle(60.0)
        p.request_streams()
        ident = vehicle_identity(p)
        log(f"vehicle: {ident['banner']} ({ident['flight_sw_version']})")
        obs = cs.run(p, cs.Ctx(home), names, log)
    finally:
        p.close()
    return {"vehicle": ident, "recorded": datetime.date.today().isoformat(),
            "observations": obs}


def flatten(d, prefix: str = "") -> dict:
    """{'a': {'b': 1}} -> {'a.b': 1}; lists stay values."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def compare(reference: dict, seen: dict, names=None) -> tuple[list, list]:
    """(unexplained, known) differences as (key, reference value, seen value[, reason])."""
    ref, got = flatten(reference), flatten(seen)
    unexplained, known = [], []
    for key in sorted(set(ref) | set(got)):
        if names and key.split(".", 1)[0] not in names:
            continue
        a, b = ref.get(key, "<absent>"), got.get(key, "<absent>")
        if a == b:
            continue
        reason = known_reason(key)
        (known if reason else unexplained).append((key, a, b, reason))
    return unexplained, known


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_fc_sim(port: int, speedup: float, extra: tuple[str, ...]) -> subprocess.Popen:
    args = [sys.executable, "-m", "fcsim.cli", "--gcs", f"udpin:127.0.0.1:{port}",
            "--speedup", f"{speedup:g}", "--no-param-store",
            "--params", str(ROOT / "examples" / "arducopter_defaults.parm"), *extra]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    """SIGTERM fc-sim's process group (it and the plant it started), then SIGKILL."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--connect", "url", default=None, metavar="URL",
              help="The vehicle, pymavlink syntax (ArduCopter SITL: tcp:127.0.0.1:5760).")
@click.option("--fc-sim", "fc_sim", is_flag=True,
              help="Start fc-sim (ArduCopter's defaults: examples/arducopter_defaults.parm) "
                   "and run against it.")
@click.option("--speedup", type=click.FloatRange(0, 100), default=10.0, show_default=True,
              help="fc-sim's --speedup with --fc-sim.")
@click.option("--fc-sim-arg", "fc_sim_args", multiple=True, metavar="ARG",
              help="Extra fc-sim argument (repeatable).")
@click.option("--record", "record_to", type=click.Path(dir_okay=False), default=None,
              help="Write the observations here (JSON).")
@click.option("--compare", "reference", type=click.Path(exists=True, dir_okay=False),
              default=None,
              help="Recording to compare with (skipped when --record is given) "
                   "[default: tests/data/conformance/arducopter-4.7.0-dev-2598e9d4.json].")
@click.option("--scenario", "names", multiple=True, metavar="NAME",
              help="Only this scenario (repeatable); --list shows them.")
@click.option("--list", "list_only", is_flag=True, help="List the scenarios and exit.")
@click.option("--home", default="{},{},{}".format(*HOME), show_default=True,
              help="The vehicle's home LAT,LON,ALT (as it was started with).")
def main(url, fc_sim, speedup, fc_sim_args, record_to, reference, names, list_only, home):
    """Run the conformance scenarios against a vehicle; record them or compare."""
    if list_only:
        for fn in cs.ordered():
            doc = (fn.__doc__ or "").strip().splitlines()
            click.echo(f"{fn.__name__:24s} {doc[0] if doc else ''}")
        return
    known = {fn.__name__ for fn in cs.ordered()}
    bad = [n for n in names if n not in known]
    if bad:
        raise click.BadParameter(f"unknown scenario {bad[0]!r} (see --list)", param_hint="--scenario")
    if bool(url) == fc_sim:
        raise click.UsageError("give exactly one of --connect URL and --fc-sim")
    try:
        home_t = tuple(float(v) for v in home.split(","))
        assert len(home_t) == 3
    except (ValueError, AssertionError):
        raise click.BadParameter("LAT,LON,ALT", param_hint="--home") from None
    proc = None
    t0 = time.monotonic()
    if fc_sim:
        port = free_port()
        proc = start_fc_sim(port, speedup, fc_sim_args)
        url = f"udpout:127.0.0.1:{port}"
    try:
        result = record(url, set(names), home_t)
    finally:
        if proc is not None:
            stop(proc)
    click.echo(f"{len(result['observations'])} scenarios in {time.monotonic() - t0:.1f} s")
    if record_to:
        Path(record_to).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
        click.echo(f"recorded to {record_to}")
        return
    ref = json.loads(Path(reference or REFERENCE).read_text())
    unexplained, known_d = compare(ref["observations"], result["observations"], set(names))
    click.echo(f"compared with {ref['vehicle']['banner']} (recorded {ref['recorded']}): "
               f"{len(unexplained)} unexplained, {len(known_d)} known differences")
    for key, a, b, reason in known_d:
        click.echo(f"  known  {key}: {a!r} -> {b!r}\n         ({reason})")
    for key, a, b, _ in unexplained:
        click.echo(f"  DIFF   {key}: reference {a!r}, this vehicle {b!r}")
    if unexplained:
        sys.exit(1)


__all__ = ["KNOWN_DIFFERENCES", "compare", "flatten", "main", "record"]

if __name__ == "__main__":
    main()
