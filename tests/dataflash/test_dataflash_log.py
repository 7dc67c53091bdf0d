"""DataFlash logs (dataflash/): the format read back by pymavlink's DFReader and
mavlogdump.py, the log folder as ArduPilot keeps it, and the logs of closed-loop flights
(one per arming, what LOG_DISARMED / LOG_BACKEND_TYPE / LOG_BITMASK say)."""
from __future__ import annotations

import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from pymavlink import DFReader

from dataflash import format as F
from dataflash.logger import EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED, FlightLogger
from dataflash.store import LogFile, erase_all, list_logs, next_number
from fc.commands import Arm, FlightMode, Land, SetMode, Takeoff
from fc.params import ParamStore
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME

HOME = (-35.363261, 149.16523, 584.0)


def read(path) -> tuple[Counter, dict[str, list]]:
    r = DFReader.DFReader_binary(str(path))
    counts, msgs = Counter(), {}
    while True:
        m = r.recv_msg()
        if m is None:
            return counts, msgs
        counts[m.get_type()] += 1
        msgs.setdefault(m.get_type(), []).append(m)


def test_every_message_reads_back_by_name_with_its_values(tmp_path):
    path = tmp_path / "one.bin"
    values = {}
    blob = [F.header_messages()]
    for m in F.MESSAGES:
        if m.id in (F.FMT_ID, F.UNIT.id, F.FMTU.id, F.MULT.id):
            continue
        row = []
        for i, c in enumerate(m.fmt):
            row.append(1000 + i if i == 0 else "abc" if c in "nNZ" else
                       (-35.5 if c == "L" else 12.25 if c in "cCeEf d" else 7))
        values[m.name] = row
        blob.append(F.pack(m, *row))
    path.write_bytes(b"".join(blob))
    counts, msgs = read(path)
    for name, row in values.items():
        got = msgs[name][0]
        for col, c, want in zip(F.BY_NAME[name].columns, F.BY_NAME[name].fmt, row):
            v = getattr(got, col)
            if c in "nNZ":
                assert v == want, (name, col)
            else:
                assert v == pytest.approx(want, abs=1e-6), (name, col, v, want)
    # the self-description: a unit and a multiplier for every column, known characters
    assert counts["FMT"] == len(F.MESSAGES) and counts["FMTU"] == len(F.MESSAGES) - 1
    for m in F.MESSAGES:
        assert set(m.units) <= set(F.UNITS) and set(m.mults) <= set(F.MULTS), m.name
    # mavlogdump.py, unmodified, reads it to the end
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                          "ATT,CTUN,PSC", str(path)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert [ln.split()[2] for ln in out.stdout.splitlines()] == ["ATT", "CTUN", "PSC"]


def test_ints_are_rounded_and_clamped_and_strings_cut():
    b = F.pack(F.EV, 1, 300)
    assert b[3:] == F.EV.struct.pack(1, 255)
    b = F.pack(F.CTUN, 0, 0, 0, 0, 0, 0, 0, 1e12, 0, 0, 0, math.nan, -1e9)
    assert F.CTUN.struct.unpack(b[3:])[-2:] == (0, -32768)
    assert F.MSG.struct.unpack(F.pack(F.MSG, 0, "x" * 100)[3:])[1] == b"x" * 64
    # scaled columns take the unscaled value; infinities clamp to the range, NaN is 0
    gps = F.GPS.struct.unpack(F.pack(F.GPS, 7, True, 3, 1000, 2300, 12.0, 1.21, 47.3977421,
                                     math.inf, -1e30, 1.0, 2.0, 3.0, 4.0, math.nan)[3:])
    assert gps[:7] == (7, 1, 3, 1000, 2300, 12, 121)
    assert gps[7:10] == (473977421, 2**31 - 1, -2**31) and gps[-1] == 0
    assert F.pack(F.EV, 2**70, 3) == F.pack(F.EV, 2**64 - 1, 3)     # TimeUS clamped


def test_the_log_folder_is_numbered_pruned_and_erased_as_ardupilots(tmp_path):
    assert next_number(tmp_path) == 1 and list_logs(tmp_path / "none") == []
    files = []
    for _ in range(4):
        f = LogFile(tmp_path, max_files=3)
        f.write(F.pack(F.MSG, 0, "hi"))
        f.close()
        files.append(f.path.name)
    assert files == ["00000001.BIN", "00000002.BIN", "00000003.BIN", "00000004.BIN"]
    assert [i.number for i in list_logs(tmp_path)] == [2, 3, 4]        # LOG_MAX_FILES 3
    assert (tmp_path / "LASTLOG.TXT").read_text().strip() == "4"
    (tmp_path / "00000004.BIN").unlink()
    assert next_number(tmp_path) == 5                                  # LASTLOG counts
    writing = LogFile(tmp_path)
    assert erase_all(tmp_path, keep=writing.path) == 2
    writing.close()
    assert [i.path for i in list_logs(tmp_path)] == [writing.path]
    counts, _ = read(writing.path)
    assert counts["FMT"] == len(F.MESSAGES)


class _Script:
    """Commands at simulation times (a ground link)."""
    uses_status = False

    def __init__(self, fc, steps):
        self.fc, self.steps = fc, list(steps)

    def poll(self, now_s, status):
        while self.steps and now_s >= self.steps[0][0]:
            self.fc.commander.handle(self.steps.pop(0)[1])
        return 0

    def send_telemetry(self, now_s, status):
        pass

    def send_statustext(self, st):
        pass


def _fly(tmp_path, steps, duration_s, **params):
    fc = FlightController(ParamStore(overrides=params), THESIS_AIRFRAME, backend="auto")
    logger = FlightLogger(fc, tmp_path, HOME, unix_at_zero_s=1.7e9)
    port = InProcessPlantPort(Plant("rigid_body", THESIS_AIRFRAME, backend="auto", seed=1))
    FlightLoop(fc, port, [_Script(fc, steps), logger], speedup=0).run(duration_s)
    logger.close()
    return logger


FLIGHT = [(0.5, SetMode(FlightMode.GUIDED)), (2.0, Arm()), (2.5, Takeoff(5.0)),
          (10.0, Land())]


def test_a_flight_leaves_one_log_per_arming_with_what_arducopter_logs(tmp_path):
    logger = _fly(tmp_path, FLIGHT + [(27.0, SetMode(FlightMode.GUIDED)), (28.0, Arm()),
                                      (28.5, Takeoff(2.0)), (32.0, Land())], 45.0)
    assert [p.name for p in logger.files] == ["00000001.BIN", "00000002.BIN"]
    counts, msgs = read(logger.files[0])
    for name in ("PARM", "MODE", "MSG", "EV", "ATT", "RATE", "CTUN", "PSC", "PSCN", "PSCD",
                 "IMU", "BARO", "GPS", "MAG", "BAT", "RCOU", "XKF1", "XKF4", "POWR", "PM",
                 "ABSE", "ABSZ",
                 "ABSU"):
        assert counts[name] > 0, name
    assert [e.Id for e in msgs["EV"]] == [EV_ARMED, EV_NOT_LANDED, EV_LAND_COMPLETE, EV_DISARMED]
    assert [m.Mode for m in msgs["MODE"]] == [FlightMode.GUIDED, FlightMode.LAND]
    t = [m.TimeUS for m in msgs["ATT"]]
    assert 9.5 < (t[-1] - t[0]) / 1e6 / (len(t) - 1) * 100 < 10.5       # 10 Hz (ATTITUDE_MED)
    assert 20 < len(msgs["IMU"]) / ((t[-1] - t[0]) / 1e6) < 30           # 25 Hz
    alt = max(m.Alt for m in msgs["CTUN"])
    assert 4.8 < alt < 5.3 and max(m.DAlt for m in msgs["CTUN"]) == pytest.approx(5.0, abs=0.01)
    gps = msgs["GPS"][-1]
    assert gps.Lat == pytest.approx(HOME[0], abs=1e-4) and gps.NSats > 5 and gps.Status == 3
    assert gps.GWk > 2000
    names = {p.Name for p in msgs["PARM"]}
    assert {"LOG_BITMASK", "ABS_C1", "ATC_RAT_RLL_P", "SIM_WIND_SPD"} <= names
    assert max(abs(m.Roll) for m in msgs["ATT"]) < 5.0
    assert all(1000 <= m.C1 <= 2000 for m in msgs["RCOU"])
    assert max(m.C1 for m in msgs["RCOU"]) > 1300                      # flying
    u = msgs["ABSU"][len(msgs["ABSU"]) // 2]
    assert u.U1 == pytest.approx(THESIS_AIRFRAME.weight_n, rel=0.2)    # hovering: the weight
    assert counts["XKF1"] == counts["IMU"]
    # the log is closed at disarm: the second arming has its own, from its own start
    _, second = read(logger.files[1])
    assert second["EV"][0].Id == EV_ARMED and second["EV"][0].TimeUS > 20e6


def test_log_disarmed_backend_and_bitmask_as_arducopter(tmp_path):
    logger = _fly(tmp_path / "a", [], 3.0, LOG_DISARMED=1)
    assert len(logger.files) == 1                                      # from boot
    assert _fly(tmp_path / "b", FLIGHT, 12.0, LOG_BACKEND_TYPE=0).files == []
    logger = _fly(tmp_path / "c", FLIGHT, 12.0, LOG_BITMASK=2)          # ATTITUDE_MED only
    counts, _ = read(logger.files[0])
    assert counts["ATT"] > 0 and counts["GPS"] == counts["IMU"] == counts["CTUN"] == 0
    assert counts["PARM"] > 0 and counts["MODE"] > 0                   # always
    logger = _fly(tmp_path / "d", FLIGHT, 12.0, LOG_BITMASK=3)          # + ATTITUDE_FAST: 50 Hz
    _, msgs = read(logger.files[0])
    t = [m.TimeUS for m in msgs["ATT"]]
    assert (t[-1] - t[0]) / 1e6 / (len(t) - 1) == pytest.approx(0.02, abs=0.002)


def test_the_log_never_stops_the_flight(tmp_path, monkeypatch):
    def broken(*a, **k):
        raise RuntimeError("disk on fire")
    monkeypatch.setattr(FlightLogger, "_attitude", broken)
    logger = _fly(tmp_path, FLIGHT, 12.0)
    assert logger.errors > 0 and logger.fc.commander.landed is not None
    assert logger.fc.last_sample.time_s == pytest.approx(12.0, abs=0.01)
    assert Path(logger.files[0]).exists()
