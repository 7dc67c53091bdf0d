"""The MAVLink parameter protocol over a ``fc.params.ParamStore``.

PARAM_REQUEST_LIST -> every parameter as PARAM_VALUE (sent in bursts by the
bridge), PARAM_REQUEST_READ by name or index, PARAM_SET -> validate, store, echo.
Values travel as float32 whatever the type; param_type is ArduCopter's for the parameter
(REAL32, or INT8/INT16/INT32 for its AP_Int8/16/32: ``ParamSpec.int_bits``; the value is
still the float). An integer parameter set to a fraction is truncated as ArduCopter does
(``fc.params.to_integer``).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Callable

from fc.params import ParamError, ParamStore
from fc.status import Severity, StatusText
from mavlink_bridge.dialect import mavlink as ml

PARAM_ID_LEN = 16
_WIRE_TYPE = {0: ml.MAV_PARAM_TYPE_REAL32, 8: ml.MAV_PARAM_TYPE_INT8,
              16: ml.MAV_PARAM_TYPE_INT16, 32: ml.MAV_PARAM_TYPE_INT32}
BURST = 25                    # PARAM_VALUEs per link per poll while a list is streaming
BY_NAME_INDEX = 65535         # ArduCopter's param_index in a reply to a read or set by name
# ArduCopter 4.7 renamed some parameters; a script for either version works here: the table
# has the released (4.6) names, and the 4.7 names are read and set as aliases, answered
# under the name asked for (they are not listed by PARAM_REQUEST_LIST).
ALIASES = {"MAV_SYSID": "SYSID_THISMAV", "MAV_GCS_SYSID": "SYSID_MYGCS"}


def table_name(name: str) -> str:
    """The table's name for a parameter name (4.7's MAV_SYSID, MAV<n+1>_* for SRn_*)."""
    if name in ALIASES:
        return ALIASES[name]
    if name.startswith("MAV") and "_" in name:
        link, _, group = name[3:].partition("_")
        if link.isdigit() and 1 <= int(link) <= 7:
            return f"SR{int(link) - 1}_{group}"
    return name


@dataclass
class ParamReply:
    """What answering one request produced: messages to send and a STATUSTEXT to announce."""

    messages: list = field(default_factory=list)
    text: StatusText | None = None
    broadcast: bool = False   # a changed value goes to every link
    name: str = ""            # the table's name of the parameter set


class ParamServer:
    def __init__(self, store: ParamStore,
                 on_param_set: Callable[[str, float], None] | None = None) -> None:
        self.store = store
        self.on_param_set = on_param_set
        for name in store.names:
            if len(name) > PARAM_ID_LEN:
                raise ValueError(f"parameter name {name!r} longer than {PARAM_ID_LEN} characters")

    @property
    def count(self) -> int:
        return len(self.store.names)

    def param_type(self, name: str) -> int:
        return _WIRE_TYPE[self.store.spec(name).int_bits]

    def value_message(self, mav, name: str, as_name: str | None = None, index: int | None = None):
        """PARAM_VALUE of ``name``, under ``as_name`` (an alias asked for) and ``index``
        (default: its index in the table)."""
        return mav.param_value_encode((as_name or name).encode("ascii"),
                                      float(self.store.get(name)), self.param_type(name),
                                      self.count, self.store.index(name) if index is None
                                      else index)

    def burst(self, mav, cursor: int, n: int = BURST) -> tuple[list, int | None]:
        """PARAM_VALUEs for indices cursor..cursor+n-1; the next cursor or None when done."""
        names = self.store.names
        out = [self.value_message(mav, names[i]) for i in range(cursor, min(cursor + n, len(names)))]
        nxt = cursor + n
        return out, (nxt if nxt < len(names) else None)

    def read(self, mav, msg) -> ParamReply:
        """PARAM_REQUEST_READ: param_index >= 0 selects by index, -1 by name."""
        names = self.store.names
        if msg.param_index >= 0:
            if msg.param_index >= len(names):
                return ParamReply()
            return ParamReply([self.value_message(mav, names[msg.param_index])])
        asked = _name(msg.param_id)
        name = table_name(asked)
        if name not in names:
            return ParamReply()
        return ParamReply([self.value_message(mav, name, asked, BY_NAME_INDEX)])

    def _snap_to_bounds(self, name: str, value: float) -> float:
        """A bound sent as float32 (e.g. 1e-5 -> 9.99999975e-06) is taken as the bound itself."""
        spec = self.store.spec(name)
        if math.isfinite(value):
            for bound in (spec.minimum, spec.maximum):
                if _f32(value) == _f32(bound):
                    return float(bound)
        return value

    def set(self, mav, msg) -> ParamReply:
        """PARAM_SET: stored and echoed to every link, or refused with a reason.

        Refused for a known name: the unchanged value is echoed (so the GCS sees the
        set did not take) and a STATUSTEXT gives the reason. Unknown name: only the
        STATUSTEXT.
        """
        asked = _name(msg.param_id)
        name = table_name(asked)
        if name not in self.store.names:
            return ParamReply(text=StatusText(Severity.WARNING, f"Param {asked} unknown"))
        value = self._snap_to_bounds(name, float(msg.param_value))
        try:
            if self.store.spec(name).read_only:
                raise ParamError(f"{name} is set by the vehicle")
            if not math.isfinite(value):
                raise ParamError(f"{name}: {value} is not finite")
            stored = self.store.set(name, value)
        except ParamError as exc:
            return ParamReply([self.value_message(mav, name, asked, BY_NAME_INDEX)],
                              StatusText(Severity.WARNING, f"Param refused: {exc}"), name=name)
        if self.on_param_set is not None:
            self.on_param_set(name, stored)
        return ParamReply([self.value_message(mav, name, asked, BY_NAME_INDEX)], broadcast=True,
                          name=name)


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _name(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\x00", 1)[0][:PARAM_ID_LEN]
