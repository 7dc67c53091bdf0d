"""Mission progress for tools/mission.py: ArduCopter's reporting rules
(ArduCopter/mode_auto.cpp, GCS_Common.cpp)."""
from __future__ import annotations

import mission_files as mf
from mission_geometry import flown_sequence, is_nav

ml = mf.ml
ON_GROUND_ENDINGS = (ml.MAV_CMD_NAV_LAND, ml.MAV_CMD_NAV_RETURN_TO_LAUNCH)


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
