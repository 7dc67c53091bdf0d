"""fc-sim --plant-airframe: the plant flies another airframe than the controller's."""
from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner

import fcsim.startup as startup
from fcsim.cli import main


def _never(*_a, **_k):
    raise AssertionError("a plant process was started")


@pytest.fixture
def light(tmp_path):
    f = tmp_path / "light.toml"
    f.write_text("[airframe]\nmass_kg = 0.3402\nrotor_kp_scale = [1.0, 1.0, 1.0, 0.9]\n")
    return f


@pytest.fixture
def plant_args(monkeypatch):
    """The argument lists fc-sim starts its shm plant processes with (they still start)."""
    seen = []
    real = startup._start_shm_plant

    def start(args, *a, **k):
        seen.append(list(args))
        return real(args, *a, **k)
    monkeypatch.setattr(startup, "_start_shm_plant", start)
    return seen


def test_the_plant_process_gets_the_plant_airframe(plant_args, light, tmp_path):
    """The plant is started with --airframe <plant file>; the controller keeps Table 3-1
    (the banner says both); a scenario flight takes off and hovers on it."""
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps([{"t": 0.1, "cmd": "mode", "mode": "GUIDED"},
                                {"t": 1.5, "cmd": "arm"}, {"t": 1.6, "cmd": "takeoff", "alt": 3.0}]))
    r = CliRunner().invoke(main, ["--no-param-store", "--speedup", "0", "--duration", "8",
                                  "--plant-link", "shm", "--plant-airframe", str(light),
                                  "--scenario", str(scen)])
    assert r.exit_code == 0, r.output
    args = plant_args[0]
    assert args[args.index("--airframe") + 1] == str(light)
    assert f"plant airframe {light} (mass 0.3402 kg), controller airframe mass 0.486 kg" \
        in r.output
    final = next(line for line in r.output.splitlines() if "final NED" in line)
    down = float(re.search(r"final NED \([-\d.]+, [-\d.]+, ([-\d.]+)\)", final).group(1))
    assert "armed True" in final and abs(down + 3.0) < 0.1, final


@pytest.mark.parametrize("argv, hint", [
    (["--plant-airframe", "{missing}"], "--plant-airframe"),
    (["--plant-airframe", "{bad}"], "--plant-airframe"),
    (["--airframe", "{light}"], "--airframe"),                 # per-rotor factors: a plant's
    (["--plant-airframe", "{light}", "--plant-addr", "127.0.0.1:9911"], "--plant-airframe"),
])
def test_bad_plant_airframe_is_a_usage_error_before_anything_starts(monkeypatch, tmp_path, light,
                                                                    argv, hint):
    monkeypatch.setattr(startup.plant_process, "start", _never)
    monkeypatch.setattr(startup, "_start_shm_plant", _never)
    bad = tmp_path / "bad.toml"
    bad.write_text("[airframe]\nmass_kgs = 0.3\n")
    argv = [a.format(missing=tmp_path / "nope.toml", bad=bad, light=light) for a in argv]
    r = CliRunner().invoke(main, ["--no-param-store", "--duration", "1", *argv])
    assert r.exit_code == 2, r.output
    assert hint in r.output


def test_in_process_runner_flies_the_plant_airframe(light):
    r = CliRunner().invoke(main, ["--in-process", "--duration", "8", "--plant-airframe",
                                  str(light)])
    assert r.exit_code == 0, r.output
    assert f"plant airframe {light}" in r.output
    takeoff = next(line for line in r.output.splitlines() if "take off to 2 m" in line)
    assert "(error 0.0" in takeoff, takeoff


def test_learnt_hover_thrust_is_saved_on_disarm_and_loaded_at_the_next_start(tmp_path):
    """MOT_HOVER_LEARN 2 (the default): a plant 30 % heavier than the model learns a hover
    thrust about 30 % above the prior, saved in the parameter store when the landing
    disarms; the next fc-sim starts with it."""
    heavy = tmp_path / "heavy.toml"
    heavy.write_text("[airframe]\nmass_kg = 0.6318\n")
    store = tmp_path / "store.parm"
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps([{"t": 0.1, "cmd": "mode", "mode": "GUIDED"},
                                {"t": 1.5, "cmd": "arm"}, {"t": 1.6, "cmd": "takeoff", "alt": 3.0},
                                {"t": 40.0, "cmd": "land"}]))
    r = CliRunner().invoke(main, ["--param-store", str(store), "--speedup", "0", "--duration",
                                  "52", "--plant-airframe", str(heavy), "--scenario", str(scen)])
    assert r.exit_code == 0, r.output
    assert "armed False" in r.output
    from fc.params import HOVER_DEFAULT
    saved = dict(line.split() for line in store.read_text().splitlines() if line[:1] != "#")
    learnt = float(saved["MOT_THST_HOVER"])
    # 35 s of hover with a 10 s time constant: within 3 % of the way to 1.3 x the prior
    assert 1.26 * HOVER_DEFAULT < learnt < 1.31 * HOVER_DEFAULT, learnt / HOVER_DEFAULT
    from fc.params import ParamStore
    from fcsim.param_storage import ParamStorage
    again = ParamStore()
    ParamStorage(store).load_into(again)
    assert again.get("MOT_THST_HOVER") == learnt


def test_seed_reaches_the_plant_process(plant_args, tmp_path):
    """--seed is handed to the plant (sitl-plant --seed): the turbulence's generator."""
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps([{"t": 0.1, "cmd": "mode", "mode": "GUIDED"}]))
    r = CliRunner().invoke(main, ["--no-param-store", "--speedup", "0", "--duration", "0.5",
                                  "--plant-link", "shm", "--seed", "7", "--scenario", str(scen)])
    assert r.exit_code == 0, r.output
    assert plant_args[0][plant_args[0].index("--seed") + 1] == "7"
