"""The DO and CONDITION commands of a mission (``MissionExecutor`` inherits them)."""
from __future__ import annotations

import math

from fc.flight.mission_items import PAYLOAD_CMDS, MissionCmd, MissionItem, mission_cmd_name
from vehicle.frames import wrap_pi
from vehicle.types import SensorSample

from fc.flight.mission_types import (MAX_ITEMS_PER_STEP, MAX_SPEED_M_S, YAW_DONE_RAD, DoState,
                                     YawSlew, condition_yaw_turn, finite, yaw_slew_rate_rad_s)


class DoCommands:
    """Starting and verifying the DO/CONDITION commands of ``MissionExecutor``."""

    def _update_do(self, s: SensorSample, reached: list[int]) -> None:
        """Start and verify the DO/CONDITION commands before the current NAV command; each
        verified one is reported reached (ArduCopter's ModeAuto::verify_command)."""
        for _ in range(MAX_ITEMS_PER_STEP):
            if self._do is not None:
                if not self._verify_do(self._do, s):
                    return
                reached.append(self._do.item.seq)
                self._do = None
            if self._do_all_done or self._do_last is None:
                return
            i = self._next_cmd(self._do_last + 1, count_jumps=False)
            if i is None or self._items[i].is_nav:
                self._do_all_done = True
                return
            self._start_do(i, s)

    def _start_do(self, idx: int, s: SensorSample, announce: bool = True) -> None:
        item = self._items[idx]
        self._do_last = idx
        self._do = d = DoState(idx, item, self._now)
        cmd = item.command
        if announce:
            self._texts.append(f"Mission: {item.seq} {mission_cmd_name(cmd)}")
        if cmd == MissionCmd.DO_CHANGE_SPEED:
            kind, v = item.param(1, 1.0), item.param(2, -1.0)
            if kind not in (2.0, 3.0) and math.isfinite(v) and 0.0 < v <= MAX_SPEED_M_S:
                self._speed = max(0.1, v)
        elif cmd == MissionCmd.CONDITION_DELAY:
            d.value = max(0.0, item.param(1, 0.0))
            if not math.isfinite(d.value):
                d.value = 0.0
        elif cmd == MissionCmd.CONDITION_YAW:
            self._start_condition_yaw(item)
        elif cmd not in PAYLOAD_CMDS:    # payload commands: done at once, nothing to move
            self._texts.append(f"Mission: item #{item.seq} skipped (unsupported)")

    def _start_condition_yaw(self, item: MissionItem) -> None:
        angle = math.radians(item.param(1, 0.0))
        rate = math.radians(item.param(2, 0.0))
        direction = item.param(3, 0.0)
        relative = item.param(4, 0.0) >= 0.5
        if not finite(angle, rate, direction):
            self._texts.append(f"Mission: yaw #{item.seq} skipped (not finite)")
            return
        start = self._yaw if self._yaw is not None else 0.0
        self._slew = YawSlew(start, condition_yaw_turn(start, angle, direction, relative),
                             yaw_slew_rate_rad_s(abs(rate), self.params.get("ATC_SLEW_YAW")),
                             self._now)
        self._yaw_fixed = True

    def _verify_do(self, d: DoState, s: SensorSample) -> bool:
        cmd = d.item.command
        if cmd == MissionCmd.CONDITION_DELAY:
            return self._now - d.t0 >= d.value
        if cmd == MissionCmd.CONDITION_YAW:
            if self._slew is None:
                return True
            yaw, done = self._slew.at(self._now)
            return done and abs(wrap_pi(s.euler_rad[2] - yaw)) <= YAW_DONE_RAD
        return True

    def _update_yaw(self, s: SensorSample) -> None:
        if self._slew is not None:
            self._yaw, _ = self._slew.at(self._now)
