"""Mission items as the flight controller sees them: local NED, SI, MAV_CMD numbers.

The MAVLink bridge converts uploaded MISSION_ITEM_INTs (degE7, frames, home) into
these; ``fc.flight.mission`` executes them in AUTO. Numbers are MAV_CMD ids so that the
two sides never need a translation table.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from vehicle.types import Vec3


class MissionCmd(enum.IntEnum):
    """The MAV_CMD ids this vehicle flies in a mission."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    CONDITION_DELAY = 112
    CONDITION_YAW = 115
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    # payload commands: stored and "done" at once (this vehicle has no servo, relay, camera,
    # mount or gripper; an ArduCopter without one does nothing visible either)
    DO_SET_RELAY = 181
    DO_REPEAT_RELAY = 182
    DO_SET_SERVO = 183
    DO_REPEAT_SERVO = 184
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_GRIPPER = 211


PAYLOAD_CMDS = frozenset({MissionCmd.DO_SET_RELAY, MissionCmd.DO_REPEAT_RELAY,
                          MissionCmd.DO_SET_SERVO, MissionCmd.DO_REPEAT_SERVO,
                          MissionCmd.DO_DIGICAM_CONTROL, MissionCmd.DO_MOUNT_CONTROL,
                          MissionCmd.DO_SET_CAM_TRIGG_DIST, MissionCmd.DO_GRIPPER})

# AP_Mission::Mission_Command::type(): the names of "Mission: N <name>"
_NAMES = {
    MissionCmd.NAV_WAYPOINT: "WP", MissionCmd.NAV_LOITER_UNLIM: "LoitUnlim",
    MissionCmd.NAV_LOITER_TIME: "LoitTime", MissionCmd.NAV_RETURN_TO_LAUNCH: "RTL",
    MissionCmd.NAV_LAND: "Land", MissionCmd.NAV_TAKEOFF: "Takeoff",
    MissionCmd.CONDITION_DELAY: "CondDelay", MissionCmd.CONDITION_YAW: "CondYaw",
    MissionCmd.DO_JUMP: "Jump", MissionCmd.DO_CHANGE_SPEED: "ChangeSpeed",
    MissionCmd.DO_SET_RELAY: "SetRelay", MissionCmd.DO_REPEAT_RELAY: "RepeatRelay",
    MissionCmd.DO_SET_SERVO: "SetServo", MissionCmd.DO_REPEAT_SERVO: "RepeatServo",
    MissionCmd.DO_DIGICAM_CONTROL: "DigiCamCtrl", MissionCmd.DO_MOUNT_CONTROL: "MountControl",
    MissionCmd.DO_SET_CAM_TRIGG_DIST: "SetCamTrigDst", MissionCmd.DO_GRIPPER: "Gripper",
}


def mission_cmd_name(command: int) -> str:
    """ArduPilot's short name of a mission command ("WP", "Takeoff", ...)."""
    return _NAMES.get(command, str(int(command)))


NAV_CMDS = frozenset({MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LOITER_UNLIM,
                      MissionCmd.NAV_LOITER_TIME, MissionCmd.NAV_RETURN_TO_LAUNCH,
                      MissionCmd.NAV_LAND, MissionCmd.NAV_TAKEOFF})


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One item. seq is the MAVLink sequence number (1..N; 0 is home and never stored here).

    pos_ned_m: target in local NED (m), None when the item has no position or the
    vehicle's current horizontal position is meant (lat = lon = 0 in MAVLink: see
    ``keep_xy``). params: param1..param4 as sent (for DO_/CONDITION_ items and
    hold time, acceptance radius, yaw of NAV items), NaN allowed where MAVLink allows.
    keep_xy: True when the item keeps the current horizontal position (ArduCopter's
    "lat/lon 0" convention, e.g. TAKEOFF or LAND at the current position).
    """

    seq: int
    command: MissionCmd
    pos_ned_m: Vec3 | None = None
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    keep_xy: bool = False

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_CMDS

    def param(self, i: int, default: float = 0.0) -> float:
        """param1..param4 (1-based); NaN gives ``default``."""
        v = self.params[i - 1]
        return default if math.isnan(v) else v


@dataclass(frozen=True, slots=True)
class Mission:
    items: tuple[MissionItem, ...] = ()

    def __len__(self) -> int:
        return len(self.items)

    @property
    def present(self) -> bool:
        """AP_Mission::present: a command besides home."""
        return len(self.items) > 0

    def by_seq(self, seq: int) -> MissionItem | None:
        i = seq - 1
        return self.items[i] if 0 <= i < len(self.items) else None
