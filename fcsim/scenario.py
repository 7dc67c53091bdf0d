"""A scripted ground link: commands applied at given simulation times (for reproducible runs).

JSON file: a list of ``{"t": seconds, "cmd": name, ...}``; names and fields:
``arm`` (force), ``disarm`` (force), ``mode`` (mode: name or number), ``takeoff``
(alt), ``land``, ``rtl``, ``goto`` (ned: [n, e, d], yaw: rad optional),
``velocity`` (ned: [vn, ve, vd]), ``speed`` (m_s), ``yaw`` (rad).
Each command is applied at the first tick whose simulation time is >= t, so a
flight depends only on simulation time, never on the wall clock.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from fc.commands import (Arm, ChangeSpeed, Command, CommandResult, ConditionYaw, Disarm,
                         FlightMode, GuidedTarget, Land, ReturnToLaunch, SetMode, Takeoff)
from fc.status import FlightStatus, StatusText


def _command(entry: dict) -> Command:
    name = entry.get("cmd")
    if name == "arm":
        return Arm(bool(entry.get("force", False)))
    if name == "disarm":
        return Disarm(bool(entry.get("force", False)))
    if name == "mode":
        mode = entry["mode"]
        return SetMode(FlightMode[mode.upper()] if isinstance(mode, str) else int(mode))
    if name == "takeoff":
        return Takeoff(float(entry["alt"]))
    if name == "land":
        return Land()
    if name == "rtl":
        return ReturnToLaunch()
    if name == "goto":
        n, e, d = (float(x) for x in entry["ned"])
        yaw = entry.get("yaw")
        return GuidedTarget(pos_ned_m=(n, e, d), yaw_rad=None if yaw is None else float(yaw))
    if name == "velocity":
        vn, ve, vd = (float(x) for x in entry["ned"])
        return GuidedTarget(vel_ned_m_s=(vn, ve, vd))
    if name == "speed":
        return ChangeSpeed(float(entry["m_s"]))
    if name == "yaw":
        return ConditionYaw(float(entry["rad"]))
    raise ValueError(f"unknown scenario command {name!r}")


@dataclass(frozen=True)
class TimedCommand:
    t_s: float
    command: Command


def load_scenario(path: str | Path) -> list[TimedCommand]:
    """Parse a scenario file; any malformed entry is an error naming its index."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a JSON list of commands")
    out = []
    for i, entry in enumerate(data):
        try:
            out.append(TimedCommand(float(entry["t"]), _command(entry)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: entry {i}: {exc}") from None
    return sorted(out, key=lambda c: c.t_s)


class ScenarioLink:
    """A GroundLink that plays TimedCommands into the commander and records the results."""

    uses_status = False   # poll() ignores the snapshot: the loop builds none for this link

    def __init__(self, commands: list[TimedCommand], handler: Callable[[Command], CommandResult]):
        self.pending = list(commands)
        self.handler = handler
        self.results: list[tuple[float, Command, CommandResult]] = []
        self.texts: list[StatusText] = []

    def poll(self, now_s: float, status: FlightStatus) -> int:
        n = 0
        while self.pending and self.pending[0].t_s <= now_s + 1e-9:
            tc = self.pending.pop(0)
            self.results.append((now_s, tc.command, self.handler(tc.command)))
            n += 1
        return n

    def send_telemetry(self, now_s: float, status: FlightStatus) -> None:
        pass

    def send_statustext(self, st: StatusText) -> None:
        self.texts.append(st)
