"""Rows 4, 4a, 4b and 6c, 6d of tools/bench.py: a complete scripted flight with pymavlink
against fc-sim at full speed, from the launch of the process (first HEARTBEAT, disarm),
and the peak RSS of its processes."""
from __future__ import annotations

import math
import socket
import statistics
import time

from bench_common import HOME, LOOPBACK, Bench, FcSimRun, fmt_cmd, met


def launch_to_heartbeat(args: list[str], tries: int = 3) -> float:
    """Seconds from launching fc-sim with ``args`` to its first HEARTBEAT on a GCS socket
    that listens before the launch (best of ``tries``; each run is stopped by its PID)."""
    from pymavlink import mavutil
    best = float("inf")
    for _ in range(tries):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((LOOPBACK, 0))
            port = s.getsockname()[1]
        conn = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:{port}")
        run = FcSimRun(["--gcs", f"udpout:{LOOPBACK}:{port}", *args])
        try:
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
            if m is None:
                raise RuntimeError("no HEARTBEAT within 30 s: " + " | ".join(run.lines[-5:]))
            best = min(best, time.perf_counter() - run.t_start)
        finally:
            conn.close()
            run.stop()
    return best


FLIGHT_RUNS = 3


def row_seconds(bench: Bench, key: str) -> float:
    """The figure row ``key`` of ``bench`` starts with (seconds for rows 4 and 4b);
    math.inf if the row is missing or says an error."""
    r = bench.rows.get(key)
    return float(r.result.split()[0]) if r is not None and r.result[:1].isdigit() else math.inf


def bench_scripted_flights(b: Bench, runs: int = FLIGHT_RUNS) -> None:
    """Rows 4, 4a, 4b, 6c, 6d from ``runs`` scripted flights, each from a launch of its
    own: those of the flight with the best row 4b (launch → disarm), as row 4a is the best
    of its launches; a note gives every flight's 4 and 4b (this machine's speed moves by
    2x within minutes: one flight says more about the host than about fc-sim)."""
    done = []
    for _ in range(runs):
        one = Bench(quick=b.quick, tmp=b.tmp)
        bench_scripted_flight(one)
        done.append(one)
    best = min(done, key=lambda one: row_seconds(one, "4b"))
    b.rows.update(best.rows)
    b.notes.extend(best.notes)
    b.errors.extend(e for one in done for e in one.errors)
    r = b.rows.get("4b")
    if r is not None:
        r.how += f"; the best of {runs} flights, each launched afresh (row 4a likewise)"
    fig = lambda key: ", ".join(f"{row_seconds(one, key):.2f}" for one in done)  # noqa: E731
    b.notes.append(f"Rows 4 and 4b are those of the best of {runs} flights by row 4b; all "
                   f"{runs}: row 4b {fig('4b')} s, row 4 {fig('4')} s (median row 4b "
                   f"{statistics.median(row_seconds(one, '4b') for one in done):.2f} s).")


def bench_scripted_flight(b: Bench) -> None:
    import mission as msn
    import mission_files as mf
    import mission_stored as ms
    from pymavlink import mavutil
    ml = mavutil.mavlink

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        gcs_port = s.getsockname()[1]
    link = msn.Link(f"udpin:{LOOPBACK}:{gcs_port}", quiet=True)
    run = FcSimRun(["--speedup", "0", "--gcs", f"udpout:{LOOPBACK}:{gcs_port}"])
    how = (f"`{fmt_cmd(run.argv)}` + a pymavlink script (`tools/mission.py` Link/upload/"
           "download) in the bench process")
    phases: list[tuple[str, float]] = []
    info: dict[str, object] = {}
    try:
        try:
            link.wait_vehicle(30)                # listening before the launch: no race
        except Exception as exc:  # noqa: BLE001 - say why fc-sim did not come up
            raise RuntimeError(f"fc-sim did not start ({exc}): " + " | ".join(run.lines[-5:]))
        t_heartbeat = time.perf_counter() - run.t_start
        # "first connection" is the vehicle's own first HEARTBEAT (not MAV_STATE_BOOT): the
        # flight controller up, as the first HEARTBEAT was before fc-sim announced its boot
        deadline = time.monotonic() + 60
        while True:
            hb = link.m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if hb is not None and hb.system_status != ml.MAV_STATE_BOOT:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the vehicle never left MAV_STATE_BOOT")
        t0 = time.perf_counter()
        boot = {"ready": t0 - run.t_start}

        def mark(name):
            phases.append((name, time.perf_counter()))

        track = link._track

        def track_boot(msg):   # simulation time (time_boot_ms) of every message from the vehicle
            tb = getattr(msg, "time_boot_ms", None)
            if tb is not None:
                boot.setdefault("first", tb)
                boot["last"] = tb
            track(msg)
        link._track = track_boot
        recv = link.recv

        def set_mode(name):
            custom = {v: k for k, v in mavutil.mode_mapping_acm.items()}[name]
            res = link.command(ml.MAV_CMD_DO_SET_MODE, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                               custom)
            if res != ml.MAV_RESULT_ACCEPTED:
                raise RuntimeError(f"mode {name} refused: {res}")

        ts, tc = link.target_system, link.target_component
        # all parameters
        got: dict[int, float] = {}
        count = None
        link.m.mav.param_request_list_send(ts, tc)
        deadline = time.monotonic() + 30
        while count is None or len(got) < count:
            if time.monotonic() > deadline:
                raise RuntimeError(f"parameters: {len(got)} of {count}")
            msg = recv({"PARAM_VALUE"}, 0.5)
            if msg is None:
                for i in range(count or 0):
                    if i not in got:
                        link.m.mav.param_request_read_send(ts, tc, b"", i)
                continue
            count = msg.param_count
            got[msg.param_index] = msg.param_value
        info["params"] = count
        mark(f"download {count} parameters")
        set_mode("GUIDED")
        mark("GUIDED (COMMAND_ACK)")
        # ready to arm: SYS_STATUS's PREARM_CHECK healthy (ArduPilot's autotest
        # wait_ready_to_arm), then arm; a refusal (the check fails again) waits again
        deadline = time.monotonic() + 60
        bit = ml.MAV_SYS_STATUS_PREARM_CHECK
        while True:
            st = recv({"SYS_STATUS"}, 1.0)
            if st is not None and st.onboard_control_sensors_health & bit and \
                    link.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ml.MAV_RESULT_ACCEPTED:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("not ready to arm / arming refused for 60 s")
        mark("ready to arm (SYS_STATUS PREARM_CHECK), arm (COMMAND_ACK)")
        res = link.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 5.0)
        if res != ml.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"takeoff refused: {res}")

        def wait_pos(pred, what, timeout=60.0):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                msg = recv({"LOCAL_POSITION_NED"}, 1.0)
                if msg is not None and pred(msg):
                    return msg
            raise RuntimeError(f"{what}: not reached")
        wait_pos(lambda p: p.z <= -4.75, "take-off to 5 m")
        mark("take off to 5 m (within 0.25 m)")
        link.m.mav.set_position_target_local_ned_send(
            0, ts, tc, ml.MAV_FRAME_LOCAL_NED, 0x0DF8, 5.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
        wait_pos(lambda p: math.dist((p.x, p.y, p.z), (5.0, 0.0, -5.0)) < 0.5, "goto (5, 0, -5)")
        mark("fly to (5, 0, -5) NED (within 0.5 m)")
        rel = ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        import pymap3d
        items = [mf.home_item(*HOME)]
        for n_m, e_m in ((10, 0), (10, 10), (0, 10), (0, 0)):
            lat, lon, _ = pymap3d.ned2geodetic(n_m, e_m, 0.0, *HOME)
            items.append(mf.Item(len(items), rel, ml.MAV_CMD_NAV_WAYPOINT, param4=math.nan,
                                 x=mf.deg_to_e7(lat), y=mf.deg_to_e7(lon), z=5.0))
        items.append(mf.Item(len(items), rel, ml.MAV_CMD_NAV_LAND, param4=math.nan, z=0.0))
        res = msn.upload(link, items)
        if res != ml.MAV_MISSION_ACCEPTED:
            raise RuntimeError(f"mission upload: {msn.result_name(res)}")
        back = msn.download(link)
        diff = ms.mission_diff(items, back)      # both as ArduCopter stores them
        if diff:
            raise RuntimeError("mission read back differs from the upload: " + "; ".join(diff))
        mark("upload + read back a 4-corner 10 m square (+ NAV_LAND)")
        set_mode("AUTO")
        link.armed = True
        reached = []
        deadline = time.monotonic() + 120
        while link.armed or not reached:
            if time.monotonic() > deadline:
                raise RuntimeError(f"mission did not end (reached {reached})")
            msg = recv({"MISSION_ITEM_REACHED", "HEARTBEAT", "LOCAL_POSITION_NED"}, 1.0)
            if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                reached.append(msg.seq)
        mark("fly the square in AUTO, land, disarm")
        wall = time.perf_counter() - t0
        info["reached"] = reached
        sim_s = (boot.get("last", 0) - boot.get("first", 0)) / 1000.0
        prev = t0
        steps = []
        for name, t in phases:
            steps.append(f"{name} {(t - prev) * 1e3:.0f} ms")
            prev = t
        b.row("4", "scripted flight at full speed, first connection (the vehicle's first "
              "HEARTBEAT after its boot) → disarm",
              f"{wall:.2f} s wall ({sim_s:.1f} s of simulated flight; waypoints reached "
              f"{reached})", "≤ 1.2 s (ArduPilot SITL at speedup 50: 2.3 s)",
              met(wall <= 1.2), how)
        link.close()
        run.stop()           # row 4's vehicle would keep two CPUs busy during row 4a
        t_default = launch_to_heartbeat([])
        b.row("4a", "launch of fc-sim → first HEARTBEAT (numba's cache warm)",
              f"{t_default:.3f} s with fc-sim's defaults; {t_heartbeat:.3f} s at --speedup 0 "
              "(both: HEARTBEAT with MAV_STATE_BOOT from the links fc-sim opens before it "
              "loads the flight controller, as ArduPilot while it initialises)", "≤ 0.4 s",
              met(max(t_default, t_heartbeat) <= 0.4),
              "best of 3 launches of `fc-sim --gcs udpout:...` (a GCS socket listening "
              "before the launch); the speedup-0 figure is row 4's own launch; Python's "
              "bytecode cache on, as a user's Python has it (`bench_common.child_env`: this "
              "machine sets PYTHONDONTWRITEBYTECODE)")
        total = boot["ready"] + wall
        b.row("4b", "launch of fc-sim → disarm of the scripted flight of row 4",
              f"{total:.2f} s ({boot['ready']:.2f} s to the vehicle's first HEARTBEAT after its "
              f"boot + {wall:.2f} s; the boot HEARTBEAT came at {t_heartbeat:.2f} s)",
              "≤ 1.2 s (ArduPilot SITL, the same script: 2.3 s)", met(total <= 1.2),
              how + "; Python's bytecode cache on (`bench_common.child_env`)")
        b.notes.append("Scripted flight (row 4), wall time per step: " + "; ".join(steps) + ".")
        b.notes.append(
            f"Launch of row 4b: first HEARTBEAT (BOOT) {t_heartbeat:.2f} s after the launch; "
            f"the vehicle's own state (first HEARTBEAT not BOOT: the flight controller built, "
            f"its compiled laws loaded, the plant up, the loop running) {boot['ready']:.2f} s; "
            f"row 4 counts from there ({wall:.2f} s).")
    except Exception as exc:  # noqa: BLE001 - a failed flight is reported, not fatal
        b.errors.append(f"4: {exc}")
        for key, what in (("4", "scripted flight at full speed, first connection (the vehicle's "
                                "first HEARTBEAT after its boot) → disarm"),
                          ("4a", "launch of fc-sim → first HEARTBEAT (numba's cache warm)"),
                          ("4b", "launch of fc-sim → disarm of the scripted flight of row 4")):
            b.row(key, what, f"error: {exc}", "", "error", how)
    finally:
        hwm = dict(run.hwm)
        link.close()
        run.stop()
    b.row("6c", "peak RSS (VmHWM), FC process of item 4 (with the MAVLink bridge)",
          f"{hwm['fc'] / 1024:.1f} MiB" if "fc" in hwm else "not read",
          how="`/proc/PID/status` polled while item 4 runs")
    b.row("6d", "peak RSS (VmHWM), plant process of item 4",
          f"{hwm['plant'] / 1024:.1f} MiB" if "plant" in hwm else "not read",
          how="`/proc/PLANT_PID/status` polled while item 4 runs")
