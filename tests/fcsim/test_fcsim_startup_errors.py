"""fc-sim's start-up order: the MAVLink endpoints and the logs are opened before any plant
process is started, and whatever fails later closes what was opened and stops the plant."""
from __future__ import annotations

import json
import socket

import pytest
from click.testing import CliRunner

import fcsim.sitl_run as sitl_run
import fcsim.startup as startup
from fcsim.cli import main



def _never(*_a, **_k):
    raise AssertionError("a plant process was started")


@pytest.mark.parametrize("link", ["shm", "udp"])
def test_unopenable_endpoint_fails_before_any_plant_is_started(monkeypatch, tmp_path, link):
    monkeypatch.setattr(startup.plant_process, "start", _never)
    monkeypatch.setattr(startup, "_start_shm_plant", _never)
    bound = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    bound.bind(("127.0.0.1", 0))   # bound, not listening: connect is refused
    try:
        for ep in (f"tcp:127.0.0.1:{bound.getsockname()[1]}", str(tmp_path / "tty") + ",57600"):
            r = CliRunner().invoke(main, ["--no-param-store", "--duration", "1", "--plant-link",
                                          link, "--gcs", ep, "--tlog", str(tmp_path / "t.tlog")])
            assert r.exit_code == 1, r.output
            assert f"cannot open MAVLink endpoint '{ep}'" in r.output
            assert not isinstance(r.exception, AssertionError)
    finally:
        bound.close()


def test_a_failure_after_the_plant_started_stops_it(monkeypatch):
    """Anything raised between the plant's start and the loop (here: the FlightLoop
    itself) closes the port and stops the plant process: none is left running."""
    started = []
    real_start = startup._start_shm_plant

    def start(*a, **k):
        channel, proc = real_start(*a, **k)
        started.append(proc)
        return channel, proc

    def broken_loop(*_a, **_k):
        raise RuntimeError("no loop today")
    monkeypatch.setattr(startup, "_start_shm_plant", start)
    monkeypatch.setattr(sitl_run, "FlightLoop", broken_loop)
    r = CliRunner().invoke(main, ["--no-param-store", "--duration", "1", "--plant-link", "shm",
                                  "--gcs", "udpout:127.0.0.1:14599"])
    assert isinstance(r.exception, RuntimeError)
    assert len(started) == 1 and started[0].poll() is not None   # stopped, not left behind


def test_no_telemetry_log_without_a_mavlink_link(tmp_path):
    """--log without --gcs (a scenario flight) writes flight.csv and no empty flight.tlog."""
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps([{"t": 0.1, "cmd": "mode", "mode": "GUIDED"}]))
    r = CliRunner().invoke(main, ["--no-param-store", "--speedup", "0", "--duration", "0.5",
                                  "--scenario", str(scen), "--log", str(tmp_path / "log")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "log" / "flight.csv").exists()
    assert not (tmp_path / "log" / "flight.tlog").exists()


def test_the_cli_run_in_a_process_of_its_own_leaves_that_process_as_it_was(tmp_path,
                                                                          monkeypatch):
    """fc-sim sets SIGTERM (its start, then its loop) and numba's lean import for its own
    run only: called in a test's process, whether it flew or failed, the handler and the
    setting are what they were before."""
    import signal
    import vehicle.jit as jit
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps([{"t": 0.1, "cmd": "mode", "mode": "GUIDED"}]))
    before = signal.getsignal(signal.SIGTERM)
    r = CliRunner().invoke(main, ["--no-param-store", "--speedup", "0", "--duration", "0.5",
                                  "--scenario", str(scen), "--bin-dir", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert signal.getsignal(signal.SIGTERM) is before and jit._LEAN_IMPORT is False

    def broken_loop(*_a, **_k):
        raise RuntimeError("no loop today")
    monkeypatch.setattr(sitl_run, "FlightLoop", broken_loop)
    r = CliRunner().invoke(main, ["--no-param-store", "--duration", "1", "--scenario",
                                  str(scen), "--bin-dir", str(tmp_path)])
    assert isinstance(r.exception, RuntimeError)
    assert signal.getsignal(signal.SIGTERM) is before and jit._LEAN_IMPORT is False
