"""ArduPilot's DataFlash log format (AP_Logger), the messages fc-sim writes.

A log is a stream of messages. Each is a 3-byte header (0xA3 0x95, the message's type id)
and its fields packed little-endian after its format string. The log describes itself:
a FMT message per type (id, length, name, format, column names), UNIT and MULT messages
(the unit and multiplier characters), and a FMTU per type (each column's unit and
multiplier). So pymavlink's DFReader, MAVExplorer, UAV Log Viewer, PlotJuggler and
mavlogdump.py read any of it by name.

Format characters (AP_Logger/LogStructure.h): b B h H i I q Q (ints), f d (float, double),
n N Z (char[4], [16], [64]), c C (int16/uint16 × 100), e E (int32/uint32 × 100),
L (int32 latitude/longitude, degE7), M (uint8 flight mode).

Names, formats, columns, units and multipliers are ArduPilot's wherever ArduPilot has the
message (ArduCopter 4.7: AP_AHRS, AC_AttitudeControl, AP_InertialSensor, AP_Baro, AP_GPS,
AP_BattMonitor, AP_NavEKF3, AP_Mission, AP_Logger), so the same analysis scripts work.
``ABSE``, ``ABSZ``, ``ABSU`` are fc-sim's own: the adaptive estimates, the backstepping
errors, the laws' commands and the mixer's limits, which ArduPilot has no message for.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

HEAD = b"\xa3\x95"
FMT_ID = 128

_STRUCT = {"b": "b", "B": "B", "h": "h", "H": "H", "i": "i", "I": "I", "q": "q", "Q": "Q",
           "f": "f", "d": "d", "n": "4s", "N": "16s", "Z": "64s", "c": "h", "C": "H",
           "e": "i", "E": "I", "L": "i", "M": "B", "a": "32h"}
_SCALED = {"c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0, "L": 1e7}
_INT = set("bBhHiIqQcCeELM")
_RANGE = {"b": (-128, 127), "B": (0, 255), "h": (-32768, 32767), "H": (0, 65535),
          "i": (-2**31, 2**31 - 1), "I": (0, 2**32 - 1), "q": (-2**63, 2**63 - 1),
          "Q": (0, 2**64 - 1), "c": (-32768, 32767), "C": (0, 65535),
          "e": (-2**31, 2**31 - 1), "E": (0, 2**32 - 1), "L": (-2**31, 2**31 - 1),
          "M": (0, 255)}

# AP_Logger's unit and multiplier characters (the ones these messages use)
UNITS = {"-": "", "?": "UNKNOWN", "A": "A", "a": "Ah", "d": "deg", "b": "B", "k": "deg/s",
         "D": "deglatitude", "e": "deg/s/s", "E": "rad/s", "G": "Gauss", "h": "degheading",
         "m": "m", "n": "m/s", "o": "m/s/s", "O": "degC", "%": "%", "s": "s", "U": "deglongitude",
         "v": "V", "P": "Pa", "w": "Ohm", "Y": "us", "z": "Hz", "X": "Wh", "#": "instance",
         "r": "rad", "S": "satellites", "x": "1/s", "y": "1/s/s"}
MULTS = {"-": 0.0, "?": 1.0, "0": 1.0, "1": 1e1, "2": 1e2, "3": 1e3, "4": 1e4, "5": 1e5,
         "6": 1e6, "7": 1e7, "!": 3.6, "/": 3600.0, "A": 1e-1, "B": 1e-2, "C": 1e-3,
         "D": 1e-4, "E": 1e-5, "F": 1e-6, "G": 1e-7, "I": 1e-9}


@dataclass(frozen=True)
class Message:
    id: int
    name: str
    fmt: str
    columns: tuple[str, ...]
    units: str
    mults: str

    def __post_init__(self) -> None:
        n = len(self.fmt)
        if not (len(self.columns) == len(self.units) == len(self.mults) == n):
            raise ValueError(f"{self.name}: format, columns, units and multipliers differ "
                             "in length")
        if len(self.name) > 4 or not set(self.fmt) <= set(_STRUCT):
            raise ValueError(f"{self.name}: bad name or format {self.fmt!r}")

    @property
    def struct(self) -> struct.Struct:
        return _structs(self)

    @property
    def length(self) -> int:
        """The whole message's length, header included (FMT's Length)."""
        return 3 + self.struct.size


_CACHE: dict[int, struct.Struct] = {}


def _structs(m: Message) -> struct.Struct:
    s = _CACHE.get(m.id)
    if s is None:
        s = _CACHE[m.id] = struct.Struct("<" + "".join(_STRUCT[c] for c in m.fmt))
    return s


def _m(id_: int, name: str, fmt: str, columns: str, units: str, mults: str) -> Message:
    return Message(id_, name, fmt, tuple(columns.split(",")), units, mults)


# self-description (AP_Logger/LogStructure.h)
FMT = _m(FMT_ID, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", "-b---", "-----")
UNIT = _m(177, "UNIT", "QbZ", "TimeUS,Id,Label", "s--", "F--")
FMTU = _m(178, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds", "s---", "F---")
MULT = _m(179, "MULT", "Qbd", "TimeUS,Id,Mult", "s--", "F--")
# events and state (AP_Logger, AP_Mission)
PARM = _m(32, "PARM", "QNff", "TimeUS,Name,Value,Default", "s---", "F---")
MSG = _m(34, "MSG", "QZ", "TimeUS,Message", "s-", "F-")
MODE = _m(40, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn", "s---", "F---")
EV = _m(41, "EV", "QB", "TimeUS,Id", "s-", "F-")
CMD = _m(42, "CMD", "QHHHffffLLfB", "TimeUS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4,Lat,Lng,Alt,Frame",
         "s-------DUm-", "F-------GG0-")
# attitude and control (AP_AHRS, AC_AttitudeControl, ArduCopter/Log.cpp)
ATT = _m(50, "ATT", "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF",
         "sddddhh-", "F000000-")
RATE = _m(51, "RATE", "Qfffffffffffff",
          "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut,AOutSlew",
          "skk-kk-kk-oo--", "F?????????BB--")
CTUN = _m(52, "CTUN", "Qffffffefffhh",
          "TimeUS,ThI,ABst,ThO,ThH,DAlt,Alt,BAlt,DSAlt,SAlt,TAlt,DCRt,CRt",
          "s----mmmmmmnn", "F----00B000BB")
# position controller: ArduCopter 4.0's PSC, and 4.1+'s per-axis PSCN/PSCE/PSCD
PSC = _m(53, "PSC", "Qffffffffffff", "TimeUS,TPX,TPY,PX,PY,TVX,TVY,VX,VY,TAX,TAY,AX,AY",
         "smmmmnnnnoooo", "F000000000000")
_PSCX = ("Qfffffffff", "smmmnnnooo", "F000000000")
PSCN = _m(54, "PSCN", _PSCX[0], "TimeUS,DPN,TPN,PN,DVN,TVN,VN,DAN,TAN,AN", *_PSCX[1:])
PSCE = _m(55, "PSCE", _PSCX[0], "TimeUS,DPE,TPE,PE,DVE,TVE,VE,DAE,TAE,AE", *_PSCX[1:])
PSCD = _m(56, "PSCD", _PSCX[0], "TimeUS,DPD,TPD,PD,DVD,TVD,VD,DAD,TAD,AD", *_PSCX[1:])
# sensors and power (AP_InertialSensor, AP_Baro, AP_GPS, AP_Compass, AP_BattMonitor)
IMU = _m(60, "IMU", "QBffffffIIfBBHH",
         "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
         "s#EEEooo--O--zz", "F-000000-----00")
BARO = _m(61, "BARO", "QBfffcfIffBf",
          "TimeUS,I,Alt,AltAMSL,Press,Temp,CRt,SMS,Offset,GndTemp,H,CPress",
          "s#mmPOnsmO-P", "F-000B0C?0-0")
GPS = _m(62, "GPS", "QBBIHBcLLeffffB",
         "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
         "s#-s-S-DUmnhnh-", "F--C-0BGGB000--")
MAG = _m(63, "MAG", "QBhhhhhhhhhBI", "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S",
         "s#GGGGGGGGG-s", "F-CCCCCCCCC-F")
BAT = _m(64, "BAT", "QBfffffcfBBB",
         "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct,H,SH",
         "s#vvAaXOw%-%", "F-000C0?0000")
RCOU = _m(65, "RCOU", "QHHHHHHHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14",
          "sYYYYYYYYYYYYYY", "F--------------")
POWR = _m(66, "POWR", "QffHHB", "TimeUS,Vcc,VServo,Flags,AccFlags,Safety", "svv---", "F00---")
# the estimator (AP_NavEKF3's XKF1)
XKF1 = _m(70, "XKF1", "QBccCfffffffccce",
          "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH",
          "s#ddhnnnnmmmkkkm", "F-BBB0000000BBBB")
XKF4 = _m(71, "XKF4", "QBcccccfffHBIHb",
          "TimeUS,C,SV,SP,SH,SM,SVT,errRP,OFN,OFE,FS,TS,SS,GPS,PI", "s#------mm-----",
          "F-------??-----")
# the loop's performance (AP_Scheduler's PM)
PM = _m(67, "PM", "QHHHIIHHIIIIIIQ", "TimeUS,LR,NLon,NL,MaxT,Mem,Load,ErrL,InE,ErC,SPIC,I2CC,I2CI,Ex,R",
        "sz---b%------ss", "F----0A------FF")
# fc-sim's own: what ArduPilot has no message for
ABSE = _m(80, "ABSE", "Qffffffffffff",
          "TimeUS,Eps,Eps2,Rho,Eta,Mu,SigZ,SigR,SigP,SigY,DstR,DstP,DstY",
          "sxxyyy----yyy", "F000000000000")
ABSZ = _m(81, "ABSZ", "Qffffffff", "TimeUS,Z1,Z2,Z3,Z4,Z5,Z6,Z7,Z8", "smnrErErE",
          "F00000000")
ABSU = _m(82, "ABSU", "QffffffffB", "TimeUS,U1,U2,U3,U4,U1A,U2A,U3A,U4A,Lim", "s---------",
          "F---------")

MESSAGES: tuple[Message, ...] = (FMT, UNIT, FMTU, MULT, PARM, MSG, MODE, EV, CMD, ATT, RATE,
                                 CTUN, PSC, PSCN, PSCE, PSCD, IMU, BARO, GPS, MAG, BAT, RCOU,
                                 POWR, PM, XKF1, XKF4, ABSE, ABSZ, ABSU)
BY_NAME = {m.name: m for m in MESSAGES}
if len({m.id for m in MESSAGES}) != len(MESSAGES):
    raise RuntimeError("two DataFlash messages share an id")


_PLANS: dict[int, tuple] = {}


def _plan(m: Message) -> tuple:
    """(header bytes, the struct's pack, the converted columns) of message ``m``, made once:
    each converted column as (index, kind, lo, hi, scale), kind 0 an int column, 1 a
    scaled int column (c C e E L), 2 a string (n N Z), 3 anything else but f and d."""
    conv = []
    for i, c in enumerate(m.fmt):
        if c in "fd":
            continue
        if c in _INT:
            lo, hi = _RANGE[c]
            conv.append((i, 1 if c in _SCALED else 0, lo, hi, _SCALED.get(c, 1.0)))
        else:
            conv.append((i, 2 if c in "nNZ" else 3, 0, 0, 1.0))
    plan = _PLANS[m.id] = (HEAD + bytes((m.id,)), _structs(m).pack, tuple(conv))
    return plan


def _to_int(v, lo: int, hi: int, scale: float) -> int:
    x = float(v) * scale
    if x != x:
        return 0
    if abs(x) == float("inf"):
        return hi if x > 0 else lo
    return max(lo, min(hi, int(round(x))))


def pack(m: Message, *values) -> bytes:
    """One message, header included. Values in the columns' order and the log's units
    (a scaled field, c C e E L, takes the unscaled value: 12.34 for 1234 in a 'c'); ints
    are rounded and clamped to the field's range, strings cut to the field's size. Only the
    columns that are not f or d are converted, by a plan made once per message type
    (``_plan``: the flight log packs ~200 messages per simulated second, and looking the
    format characters up for each field was a third of its cost)."""
    head, spack, conv = _PLANS.get(m.id) or _plan(m)
    if conv:
        values = list(values)
        for i, kind, lo, hi, scale in conv:
            v = values[i]
            if kind == 0:
                if type(v) is int and lo <= v <= hi:     # the common case: as it is
                    continue
                values[i] = _to_int(v, lo, hi, scale)
            elif kind == 1:
                values[i] = _to_int(v, lo, hi, scale)
            elif kind == 2:
                values[i] = v.encode("ascii", "replace") if isinstance(v, str) else bytes(v)
            else:
                values[i] = float(v)
    return head + spack(*values)


def header_messages(time_us: int = 0) -> bytes:
    """FMT of every message, then UNIT, MULT and FMTU: what a log starts with."""
    out = [pack(FMT, m.id, m.length, m.name, m.fmt, ",".join(m.columns)) for m in MESSAGES]
    out += [pack(UNIT, time_us, ord(k), v) for k, v in UNITS.items()]
    out += [pack(MULT, time_us, ord(k), v) for k, v in MULTS.items()]
    out += [pack(FMTU, time_us, m.id, m.units, m.mults) for m in MESSAGES if m.id != FMT_ID]
    return b"".join(out)
