"""The ground side of the conformance scenarios: one MAVLink connection that keeps what a
script could see of the vehicle (tools/conformance.py).

``Probe`` sends GCS heartbeats at 5 Hz of wall time from a thread (pausable: the failsafe
scenarios stop them), and every receive keeps track of HEARTBEAT (mode, armed), STATUSTEXT,
MISSION_ITEM_REACHED and changes of MISSION_CURRENT, with the wall time, so a scenario
asks "what was said since t0" without losing messages to a filtered wait.
"""
from __future__ import annotations

import os
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

ml = mavutil.mavlink
GCS_SYSID, GCS_COMPID = 255, 190
PREARM_BIT = ml.MAV_SYS_STATUS_PREARM_CHECK


class ProbeError(RuntimeError):
    """The vehicle did not do what a step waited for (the message says what)."""


def result_name(enum: str, value: int | None) -> str:
    if value is None:
        return "none"
    e = ml.enums[enum].get(value)
    return e.name if e is not None else str(value)


class Probe:
    def __init__(self, url: str, baud: int = 57600) -> None:
        self.conn = mavutil.mavlink_connection(url, baud=baud, source_system=GCS_SYSID,
                                               source_component=GCS_COMPID, autoreconnect=True)
        self.sysid = self.compid = 1
        self.mode: str | None = None
        self.armed = False
        self.texts: list[tuple[float, int, str]] = []        # (wall s, severity, text)
        self.reached: list[tuple[float, int]] = []           # (wall s, seq)
        self.current: list[tuple[float, tuple]] = []         # (wall s, (seq, total, state, mode))
        self.armed_changes: list[tuple[float, bool]] = []
        self.modes: list[tuple[float, str]] = []             # (wall s, mode) at each change
        self.alts: list[tuple[float, float]] = []            # (wall s, relative alt m)
        self.last: dict[str, object] = {}
        self.beating = threading.Event()
        self.beating.set()
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        self._hb = threading.Thread(target=self._heartbeats, daemon=True)
        self._hb.start()

    def close(self) -> None:
        self._stop.set()
        self._hb.join(2.0)
        self.conn.close()

    def _heartbeats(self) -> None:
        while not self._stop.is_set():
            if self.beating.is_set():
                with self._send_lock:
                    self.conn.mav.heartbeat_send(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._stop.wait(0.2)

    def send(self, name: str, *args) -> None:
        with self._send_lock:
            getattr(self.conn.mav, name + "_send")(*args)

    # ------------------------------------------------------------------ receiving
    def _track(self, m) -> None:
        t = m.get_type()
        if m.get_srcSystem() != self.sysid or t == "BAD_DATA":
            return
        now = time.monotonic()
        self.last[t] = m
        if t == "HEARTBEAT" and m.get_srcComponent() == self.compid:
            mode = mavutil.mode_string_v10(m)
            if mode != self.mode:
                self.modes.append((now, mode))
            self.mode = mode
            armed = bool(m.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed != self.armed:
                self.armed_changes.append((now, armed))
            self.armed = armed
        elif t == "GLOBAL_POSITION_INT":
            self.alts.append((now, m.relative_alt / 1000.0))
        elif t == "STATUSTEXT":
            self.texts.append((now, m.severity, m.text))
        elif t == "MISSION_ITEM_REACHED":
            self.reached.append((now, m.seq))
        elif t == "MISSION_CURRENT":
            c = (m.seq, m.total, m.mission_state, m.mission_mode)
            if not self.current or self.current[-1][1] != c:
                self.current.append((now, c))

    def recv(self, types, timeout: float = 5.0, cond=None):
        """The next message of one of ``types`` (a str or a list) from the vehicle for which
        cond(msg) is true, or None after timeout (wall s); everything read is tracked."""
        types = [types] if isinstance(types, str) else list(types)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.25))
            if m is None:
                continue
            self._track(m)
            if m.get_type() in types and m.get_srcSystem() == self.sysid \
                    and (cond is None or cond(m)):
                return m

    def pump(self, wall_s: float) -> None:
        """Read and track for wall_s seconds."""
        self.recv([], wall_s)

    def until(self, test, what: str, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not test():
            if time.monotonic() > deadline:
                raise ProbeError(f"{what}: not within {timeout:g} s (last texts "
                                 f"{[t for _, _, t in self.texts[-5:]]})")
            self.recv([], 0.25)

    def max_alt_since(self, t0: float) -> float:
        return max((a for t, a in self.alts if t >= t0), default=float("nan"))

    def texts_since(self, t0: float, *prefixes: str) -> list[str]:
        return [x for t, _, x in self.texts if t >= t0 and (not prefixes or x.startswith(prefixes))]

    # ------------------------------------------------------------------ vehicle
    def wait_vehicle(self, timeout: float = 30.0) -> None:
        hb = None
        deadline = time.monotonic() + timeout
        while hb is None and time.monotonic() < deadline:
            m = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None and m.autopilot != ml.MAV_AUTOPILOT_INVALID:
                hb = m
        if hb is None:
            raise ProbeError(f"no vehicle heartbeat within {timeout:g} s")
        self.sysid, self.compid = hb.get_srcSystem(), hb.get_srcComponent()
        self._track(hb)

    def request_streams(self, rate_hz: int = 4) -> None:
        self.send("request_data_stream", self.sysid, self.compid, ml.MAV_DATA_STREAM_ALL,
                  rate_hz, 1)

    def wait_ready(self, timeout: float = 180.0) -> None:
        """Until SYS_STATUS reports the pre-arm checks passing (an ArduCopter booting needs
        its EKF and a GPS fix, ~40 s of simulated time)."""
        self.until(lambda: (s := self.last.get("SYS_STATUS")) is not None
                   and s.onboard_control_sensors_health & PREARM_BIT, "ready to arm", timeout)

    def command(self, cmd: int, *params: float, timeout: float = 3.0) -> str:
        p = (list(params) + [0.0] * 7)[:7]
        self.send("command_long", self.sysid, self.compid, cmd, 0, *p)
        ack = self.recv("COMMAND_ACK", timeout, lambda a: a.command == cmd)
        return result_name("MAV_RESULT", None if ack is None else ack.result)

    def set_mode(self, name: str) -> str:
        number = mavutil.mode_mapping_bynumber(ml.MAV_TYPE_QUADROTOR)
        mode = next(k for k, v in number.items() if v == name)
        res = self.command(ml.MAV_CMD_DO_SET_MODE, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        self.recv("HEARTBEAT", 2.0, lambda h: h.get_srcComponent() == self.compid)
        return res

    def arm(self, force: bool = False) -> str:
        return self.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)

    def disarm(self, force: bool = False) -> str:
        return self.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def arm_when_ready(self, timeout: float = 120.0) -> None:
        """Arm, retried until the vehicle is armed (a vehicle may accept and disarm at once
        while a latched failsafe clears)."""
        deadline = time.monotonic() + timeout
        while True:
            if self.arm() == "MAV_RESULT_ACCEPTED":
                try:
                    self.until(lambda: self.armed, "armed", 5.0)
                    return
                except ProbeError:
                    pass
            if time.monotonic() > deadline:
                raise ProbeError(f"could not arm within {timeout:g} s (last texts "
                                 f"{[t for _, _, t in self.texts[-5:]]})")
            self.pump(1.0)

    def takeoff(self, alt_m: float, timeout: float = 60.0) -> None:
        res = self.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
        if res != "MAV_RESULT_ACCEPTED":
            raise ProbeError(f"take-off refused: {res} (mode {self.mode}, armed {self.armed}, "
                             f"last texts {[t for _, _, t in self.texts[-5:]]})")
        self.until(lambda: (p := self.last.get("GLOBAL_POSITION_INT")) is not None
                   and p.relative_alt > (alt_m - 0.5) * 1000, f"take-off to {alt_m:g} m", timeout)

    def param(self, name: str, timeout: float = 2.0):
        """PARAM_VALUE of a read by name, or None (no answer)."""
        self.send("param_request_read", self.sysid, self.compid, name.encode(), -1)
        return self.recv("PARAM_VALUE", timeout, lambda m: m.param_id == name)

    def set_param(self, name: str, value: float, timeout: float = 2.0, tries: int = 1):
        """PARAM_VALUE answering a PARAM_SET, or None (no answer); asked again up to
        ``tries`` times until the answer holds the value."""
        v = None
        for _ in range(tries):
            self.send("param_set", self.sysid, self.compid, name.encode(), value,
                      ml.MAV_PARAM_TYPE_REAL32)
            v = self.recv("PARAM_VALUE", timeout, lambda m: m.param_id == name)
            if v is not None and abs(v.param_value - value) < 1e-6 * max(1.0, abs(value)):
                break
        return v

    def configure(self, **params: float) -> None:
        """Set parameters, each confirmed; ProbeError if the vehicle does not take one."""
        for name, value in params.items():
            v = self.set_param(name, value, tries=3)
            if v is None or abs(v.param_value - value) > 1e-6 * max(1.0, abs(value)):
                raise ProbeError(f"{name} = {value:g} not taken ({v and v.param_value})")
