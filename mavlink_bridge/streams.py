"""Message intervals in simulation time: defaults, SET_MESSAGE_INTERVAL and ArduPilot's stream groups.

One ``StreamScheduler`` per link (ArduPilot also keeps rates per channel). Times
are simulation seconds; the scheduler never reads a clock.
"""
from __future__ import annotations

import math

from fc.params import ParamStore
from mavlink_bridge.dialect import mavlink as ml

# REQUEST_DATA_STREAM groups: ArduCopter's stream tables (GCS_MAVLink_Parameters.cpp in
# 4.7, ArduCopter/GCS_Mavlink.cpp before), restricted to the messages this bridge can
# produce. POSITION_TARGET_LOCAL_NED stands for ArduCopter's POSITION_TARGET_GLOBAL_INT and
# EXTENDED_SYS_STATE sits with the status group; DEBUG_VECT (the loop's timing, this
# project's own) with EXTRA3, so a link whose streams are all 0 sends nothing but HEARTBEAT,
# as a factory ArduCopter. HEARTBEAT belongs to no group (1 Hz, always); HOME_POSITION is
# sent when home changes and on request, as ArduCopter does.
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    ml.MAV_DATA_STREAM_RAW_SENSORS: (ml.MAVLINK_MSG_ID_RAW_IMU, ml.MAVLINK_MSG_ID_SCALED_PRESSURE),
    ml.MAV_DATA_STREAM_EXTENDED_STATUS: (ml.MAVLINK_MSG_ID_SYS_STATUS,
                                         ml.MAVLINK_MSG_ID_GPS_RAW_INT,
                                         ml.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
                                         ml.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                                         ml.MAVLINK_MSG_ID_MISSION_CURRENT),
    ml.MAV_DATA_STREAM_RC_CHANNELS: (ml.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    ml.MAV_DATA_STREAM_RAW_CONTROLLER: (),
    ml.MAV_DATA_STREAM_POSITION: (ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                  ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    ml.MAV_DATA_STREAM_EXTRA1: (ml.MAVLINK_MSG_ID_ATTITUDE, ml.MAVLINK_MSG_ID_SIMSTATE),
    ml.MAV_DATA_STREAM_EXTRA2: (ml.MAVLINK_MSG_ID_VFR_HUD,),
    ml.MAV_DATA_STREAM_EXTRA3: (ml.MAVLINK_MSG_ID_SYSTEM_TIME, ml.MAVLINK_MSG_ID_WIND,
                                ml.MAVLINK_MSG_ID_BATTERY_STATUS,
                                ml.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
                                ml.MAVLINK_MSG_ID_DEBUG_VECT),
}
STREAM_GROUPS[ml.MAV_DATA_STREAM_ALL] = tuple(
    m for group in list(STREAM_GROUPS.values()) for m in group)
# the SRn_<name> parameter of each group (ArduCopter's names)
GROUP_PARAM = {ml.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS",
               ml.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
               ml.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN",
               ml.MAV_DATA_STREAM_RAW_CONTROLLER: "RAW_CTRL",
               ml.MAV_DATA_STREAM_POSITION: "POSITION", ml.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
               ml.MAV_DATA_STREAM_EXTRA2: "EXTRA2", ml.MAV_DATA_STREAM_EXTRA3: "EXTRA3"}
PARAM_GROUP = {name: group for group, name in GROUP_PARAM.items()}
UNGROUPED_RATES_HZ = {ml.MAVLINK_MSG_ID_HEARTBEAT: 1.0, ml.MAVLINK_MSG_ID_HOME_POSITION: 0.0}


def rates_for_groups(group_rates_hz: dict[int, float]) -> dict[int, float]:
    """Each message's rate (Hz) for the stream-group rates given (SRn_* values)."""
    out = dict(UNGROUPED_RATES_HZ)
    for group, name in GROUP_PARAM.items():
        for msg_id in STREAM_GROUPS[group]:
            out[msg_id] = float(group_rates_hz.get(group, 0.0))
    return out


def link_rates(params, link_index: int) -> dict[int, float]:
    """The message rates of the link_index-th link from its SRn_* parameters (SR6 for the
    seventh and later links)."""
    n = min(link_index, 6)
    return rates_for_groups({group: params.get(f"SR{n}_{name}")
                             for group, name in GROUP_PARAM.items()})


MAX_RATE_HZ = 400.0           # faster requests are clamped (one message per 2.5 ms)


DEFAULT_RATES_HZ: dict[int, float] = link_rates(ParamStore(), 0)   # SR0_* at their defaults


class StreamScheduler:
    """Which periodic messages are due at a simulation time.

    interval None = disabled. A changed interval restarts that stream at the next
    ``due`` call. If time goes backwards (a reset), the schedule restarts.

    ``due`` is called every control tick; between two due messages it only compares
    the time with the earliest next due time (``next_due_s``).
    """

    def __init__(self, defaults_hz: dict[int, float] | None = None) -> None:
        self._defaults = dict(DEFAULT_RATES_HZ if defaults_hz is None else defaults_hz)
        self._interval_s: dict[int, float | None] = {
            m: self._hz_to_interval(hz) for m, hz in self._defaults.items()}
        self._next_s: dict[int, float | None] = {m: None for m in self._defaults}
        self._last_now_s: float | None = None
        self._next_min_s = -math.inf      # earliest next due time (-inf: a stream restarts)

    def next_due_s(self) -> float:
        """Simulation time from which ``due`` returns something (-inf: at the next call)."""
        return self._next_min_s

    @staticmethod
    def _hz_to_interval(hz: float) -> float | None:
        if not math.isfinite(hz) or hz <= 0.0:
            return None
        return 1.0 / min(hz, MAX_RATE_HZ)

    def available(self, msg_id: int) -> bool:
        return msg_id in self._defaults

    def set_interval_us(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 disable, 0 default rate, > 0 interval in µs.

        Returns False for a message this link cannot stream or a bad interval.
        """
        if not self.available(msg_id) or not math.isfinite(interval_us):
            return False
        if interval_us == -1:
            iv = None
        elif interval_us == 0:
            iv = self._hz_to_interval(self._defaults[msg_id])
        elif interval_us > 0:
            iv = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        else:
            return False
        self._interval_s[msg_id] = iv
        self._next_s[msg_id] = None
        self._next_min_s = -math.inf
        return True

    def set_rate_hz(self, msg_id: int, rate_hz: float) -> None:
        """One message's rate in Hz, 0 = stop; it also becomes the rate SET_MESSAGE_INTERVAL 0
        returns to (ArduCopter: the stream rate now in RAM)."""
        if self.available(msg_id):
            self._defaults[msg_id] = rate_hz
            self._interval_s[msg_id] = self._hz_to_interval(rate_hz)
            self._next_s[msg_id] = None
            self._next_min_s = -math.inf

    def set_group_rate(self, group: int, rate_hz: float) -> None:
        """REQUEST_DATA_STREAM / an SRn_* set: every message of the group at rate_hz (it
        overrides earlier SET_MESSAGE_INTERVALs of those messages, as ArduCopter's)."""
        for msg_id in STREAM_GROUPS.get(group, ()):
            self.set_rate_hz(msg_id, rate_hz)

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL semantics: -1 disabled, 0 not available, else the interval in µs."""
        if not self.available(msg_id):
            return 0
        iv = self._interval_s[msg_id]
        return -1 if iv is None else int(round(iv * 1e6))

    def due(self, now_s: float) -> list[int]:
        """Message ids to send now; advances each stream by its interval (missed slots are dropped)."""
        last = self._last_now_s
        self._last_now_s = now_s
        if last is not None and now_s < last:
            self._next_s = {m: None for m in self._next_s}
            self._next_min_s = -math.inf
        elif now_s + 1e-9 < self._next_min_s:
            return []                     # the per-tick case: nothing due yet
        out = []
        next_min = math.inf
        for msg_id, iv in self._interval_s.items():
            if iv is None:
                continue
            nxt = self._next_s[msg_id]
            if nxt is None:
                nxt = now_s
            if now_s + 1e-9 >= nxt:
                out.append(msg_id)
                nxt += iv
                if nxt <= now_s:          # fell behind by more than one interval
                    nxt = now_s + iv
            self._next_s[msg_id] = nxt
            if nxt < next_min:
                next_min = nxt
        self._next_min_s = next_min
        return out
