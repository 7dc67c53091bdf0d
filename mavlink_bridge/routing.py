"""Routing of every decoded message, and the gate in front of the flight controller.

``Routing`` is that part of ``bridge.MavlinkBridge`` (a mixin): ``_dispatch`` checks the
signature (with a signing key), drops our own echo and hands the message to its handler
(``handlers``); ``_for_us`` checks the target; ``_call`` is the only way to the flight
controller's ``handler`` and lets no non-finite number through (``_nonfinite_field``).
Refusals are counted and logged (``_refused``; ``_log``: the same line at most once per
LOG_INTERVAL_S of wall time) and said as STATUSTEXT where ArduCopter would (``_warn``:
rate-limited per text and to MAX_WARNINGS_PER_S in all, in simulation time).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time

from fc.commands import Command, CommandResult, Result
from fc.status import FlightStatus, Severity, StatusText
from mavlink_bridge import inbound
from mavlink_bridge.links import _Link

log = logging.getLogger(__name__)

MAX_WARN_KEYS = 64
MAX_WARNINGS_PER_S = 10           # refusal STATUSTEXTs per simulated second, all texts together
LOG_INTERVAL_S = 1.0              # the same log line at most once per wall second (rest counted)


class Routing:
    """Dispatch, target checks, the handler gate and refusals of a ``MavlinkBridge``."""

    def _log(self, key: str, level: int, fmt: str, *args) -> None:
        """Python logging, the same key at most once per LOG_INTERVAL_S of wall time."""
        now = time.monotonic()
        last = self._log_last.get(key)
        if last is not None and now - last < LOG_INTERVAL_S:
            self.stats["log_suppressed"] += 1
            return
        if len(self._log_last) >= 4 * MAX_WARN_KEYS:
            self._log_last.clear()
        self._log_last[key] = now
        log.log(level, fmt, *args)

    def _refused(self, kind: str, reason: str, level: int = logging.INFO) -> None:
        """Count and log one refusal (the answer on the wire is the caller's)."""
        self.stats["refused"] += 1
        self._log("refused:" + kind + reason, level, "refused %s: %s", kind, reason)

    def _answer_refusal(self, kind: str, res) -> None:
        """A refusal by the vehicle: a STATUSTEXT when the result says so (input ArduCopter
        would take), else only fc-sim's log, as ArduCopter refuses it silently."""
        if res.say and res.reason:
            self._warn(res.reason)
        else:
            self._refused(kind, res.reason or "refused")

    def _warn(self, text: str, severity: Severity = Severity.WARNING) -> None:
        """Rate-limited (per text, and MAX_WARNINGS_PER_S in all, in simulation time) STATUSTEXT."""
        self._log("warn:" + text, logging.WARNING, "refusal: %s", text)
        last = self._last_warn_s.get(text)
        if last is not None and 0.0 <= self._now_s - last < self._warn_interval_s:
            self.stats["warnings_suppressed"] += 1
            return
        start, n = self._warn_window
        if not 0.0 <= self._now_s - start < 1.0:
            start, n = self._now_s, 0
        if n >= MAX_WARNINGS_PER_S:
            self.stats["warnings_suppressed"] += 1
            return
        self._warn_window = (start, n + 1)
        if len(self._last_warn_s) >= MAX_WARN_KEYS:
            self._last_warn_s.clear()
        self._last_warn_s[text] = self._now_s
        self.stats["warnings_sent"] += 1
        self.send_statustext(StatusText(severity, text))

    def _for_us(self, target_system: int, target_component: int | None) -> bool:
        if inbound.addressed_to_us(target_system, target_component, self.sysid, self.compid):
            return True
        self.stats["ignored_other_target"] += 1
        return False

    def _call(self, cmd: Command) -> CommandResult:
        bad = _nonfinite_field(cmd)
        if bad is not None:                  # a decoder let something through: never the handler
            self.stats["nonfinite_blocked"] += 1
            self.stats["refused"] += 1
            log.error("blocked %s: field %s not finite", type(cmd).__name__, bad)
            return CommandResult(Result.FAILED, f"{type(cmd).__name__}: {bad} not finite")
        try:
            res = self.handler(cmd)
        except Exception as exc:
            self.stats["handler_errors"] += 1
            log.exception("handler failed on %r", cmd)
            return CommandResult(Result.FAILED, f"internal error: {exc}")
        if not isinstance(res, CommandResult):
            self.stats["handler_errors"] += 1
            return CommandResult(Result.FAILED, "handler returned no result")
        if not res.ok:
            self.stats["refused"] += 1
        return res

    def _dispatch(self, link: _Link, msg, now_s: float, status: FlightStatus) -> int:
        self.stats["received"] += 1
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.stats["bad"] += 1
            return 0
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            self.stats["own_echo"] += 1      # our own traffic looped back
            return 0
        if self.verifier is not None:
            v = self.verifier.check(msg.get_msgId(), msg.get_msgbuf())
            self.stats[v.reason] += 1
            if not v.accepted:               # not executed, not answered (docs/safety.md)
                self._log(f"sign:{v.reason}:{mtype}", logging.WARNING,
                          "%s: %s %s from %d/%d refused", link.endpoint, v.reason, mtype,
                          msg.get_srcSystem(), msg.get_srcComponent())
                return 0
        fn = self._dispatch_table.get(mtype)
        if fn is None:
            self.stats["unhandled"] += 1
            return 1
        try:
            fn(link, msg, now_s, status)
        except Exception:
            self.stats["errors"] += 1
            log.exception("handling %s failed", mtype)
        return 1


def _nonfinite_field(obj, path: str = "", depth: int = 0) -> str | None:
    """The first float (in a dataclass, tuple, list) that is inf or NaN, by path; else None.

    Mission items are the one place where MAVLink itself gives NaN a meaning ("use the
    default": acceptance radius p2, yaw p4): there NaN passes, infinity does not.
    """
    if depth > 6:
        return None
    if isinstance(obj, float):
        if math.isnan(obj) and ".params[" in path and "items[" in path:
            return None
        return None if math.isfinite(obj) else (path or "value")
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            bad = _nonfinite_field(getattr(obj, f.name), f"{path}.{f.name}".lstrip("."), depth + 1)
            if bad is not None:
                return bad
        return None
    if isinstance(obj, (tuple, list)):
        for i, x in enumerate(obj):
            bad = _nonfinite_field(x, f"{path}[{i}]", depth + 1)
            if bad is not None:
                return bad
    return None
