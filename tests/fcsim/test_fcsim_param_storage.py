"""fcsim.param_storage: atomic .parm saves, crash safety (simulated and a real SIGKILL), loading."""
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import fcsim.param_storage as ps
from fc.params import PARAM_SPECS, ParamStore
from fcsim.parm_file import load_parm_file

REPO = Path(__file__).resolve().parents[2]


def _temps(directory: Path) -> list[Path]:
    return [p for p in directory.iterdir() if p.name.endswith(".tmp")]


def test_atomic_write_produces_exact_content(tmp_path):
    target = tmp_path / "sub" / "params.parm"  # the directory is created
    ps.save_params(target, {"RTL_ALT": 3000.0, "ABS_C1": 20.5, "ANGLE_MAX": 4500.0,
                            "ABS_LAM2": 1e-6, "MOT_SPIN_ARM": 0.1})
    assert target.read_text() == (
        f"{ps.HEADER}\n"
        "ABS_C1 20.5\n"
        "ABS_LAM2 1e-06\n"
        "ANGLE_MAX 4500\n"
        "MOT_SPIN_ARM 0.1\n"
        "RTL_ALT 3000\n")
    assert _temps(target.parent) == []


def test_full_set_of_defaults_round_trips(tmp_path):
    target = tmp_path / "params.parm"
    defaults = ParamStore().as_dict()
    ps.save_params(target, defaults)
    lines = target.read_text().splitlines()
    assert lines[0].startswith("#")
    names = [ln.split()[0] for ln in lines[1:]]
    assert names == sorted(s.name for s in PARAM_SPECS)  # the full set, sorted
    # read back into a store where every value differs from its default
    other = ParamStore(overrides={s.name: (s.maximum if s.default != s.maximum else s.minimum)
                                  for s in PARAM_SPECS})
    assert load_parm_file(target, other) == []
    assert other.as_dict() == defaults


def test_awkward_values_round_trip_exactly(tmp_path):
    store = ParamStore()
    store.set("ABS_C1", 0.1 + 0.2)
    store.set("ABS_LAM1", 1e-5)
    store.set("ABS_LAM2", 123.456789012345678)
    store.set("RTL_ALT", 299999.0)
    target = tmp_path / "p.parm"
    ps.save_params(target, store.as_dict())
    back = ParamStore()
    load_parm_file(target, back)
    assert back.as_dict() == store.as_dict()


def test_replace_failure_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "params.parm"
    ps.save_params(target, {"RTL_ALT": 1500.0})
    before = target.read_bytes()

    def crash(*_a, **_k):
        raise OSError("simulated crash before rename")
    monkeypatch.setattr(ps.os, "replace", crash)
    with pytest.raises(OSError, match="simulated"):
        ps.save_params(target, {"RTL_ALT": 3000.0})
    assert target.read_bytes() == before
    assert _temps(tmp_path) == []


def test_crash_between_temp_write_and_replace_leaves_old_file(tmp_path, monkeypatch):
    target = tmp_path / "params.parm"
    ps.save_params(target, {"RTL_ALT": 1500.0})
    before = target.read_bytes()
    seen = {}

    def die():
        # the temp file is complete and on disk at this point; the target is untouched
        (tmp,) = _temps(tmp_path)
        seen["tmp"] = tmp.read_text()
        assert target.read_bytes() == before
        raise KeyboardInterrupt  # a BaseException, like an interrupt mid-save
    monkeypatch.setattr(ps, "_before_replace", die)
    with pytest.raises(KeyboardInterrupt):
        ps.save_params(target, {"RTL_ALT": 3000.0})
    assert seen["tmp"] == ps.format_parm({"RTL_ALT": 3000.0})
    assert target.read_bytes() == before
    assert _temps(tmp_path) == []


def test_crash_on_first_save_leaves_no_partial_target(tmp_path, monkeypatch):
    target = tmp_path / "params.parm"
    monkeypatch.setattr(ps.os, "replace", lambda *_a: (_ for _ in ()).throw(OSError("boom")))
    with pytest.raises(OSError):
        ps.save_params(target, {"RTL_ALT": 3000.0})
    assert not target.exists()
    assert _temps(tmp_path) == []


def test_fsync_of_file_and_directory_before_and_after_replace(tmp_path, monkeypatch):
    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(ps.os, "fsync", lambda fd: (calls.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(ps.os, "replace", lambda a, b: (calls.append("replace"), real_replace(a, b))[1])
    ps.save_params(tmp_path / "p.parm", {"RTL_ALT": 1.0})
    assert calls == ["fsync", "replace", "fsync"]  # temp file, rename, directory


# --- a real SIGKILL in the middle of a save ----------------------------------------------

_CHILD = textwrap.dedent("""
    import sys, time
    import fcsim.param_storage as ps
    target, mode = sys.argv[1], sys.argv[2]
    if mode == "window":
        def window():
            print("window", flush=True)  # temp written and fsync-ed, replace not done yet
            time.sleep(5)
        values = ps.ParamStore().as_dict()
        values["RTL_ALT"] = 200.0
        ps.save_params(target, values)   # version 200 complete, no window on this one
        print("saved", flush=True)
        ps._before_replace = window
        values["RTL_ALT"] = 300.0
        ps.save_params(target, values)   # killed inside the window
    else:
        i = 0
        print("start", flush=True)
        while True:                      # large files, saved back to back until killed
            i += 1
            ps.atomic_write_text(target, f"# version {i}\\n" + (f"X{i % 10} 1\\n" * 200_000))
""")


def _child(tmp_path, target, mode):
    script = tmp_path / "child.py"
    script.write_text(_CHILD)
    return subprocess.Popen([sys.executable, str(script), str(target), mode], cwd=REPO,
                            stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})


def test_sigkill_between_temp_write_and_replace_keeps_previous_version(tmp_path):
    target = tmp_path / "params.parm"
    child = _child(tmp_path, target, "window")
    try:
        assert child.stdout.readline().strip() == "saved"
        assert child.stdout.readline().strip() == "window"
        os.kill(child.pid, signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL
    values = ParamStore().as_dict()
    values["RTL_ALT"] = 200.0
    assert target.read_text() == ps.format_parm(values)  # the previous complete version
    assert len(_temps(tmp_path)) == 1  # the orphan temp (complete, never renamed) stays
    # the orphan does not disturb loading nor the next save
    storage = ps.ParamStorage(target)
    store = ParamStore()
    assert storage.load_into(store) == [] and store.get("RTL_ALT") == 200.0
    assert storage.record("RTL_ALT", 250.0)
    assert "RTL_ALT 250\n" in target.read_text()


@pytest.mark.parametrize("delay_s", [0.15, 0.3, 0.45, 0.6, 0.77])
def test_sigkill_at_a_random_moment_of_repeated_large_saves(tmp_path, delay_s):
    target = tmp_path / "big.parm"
    child = _child(tmp_path, target, "loop")
    try:
        assert child.stdout.readline().strip() == "start"
        deadline = time.time() + 20
        while not target.exists() and time.time() < deadline:
            time.sleep(0.01)
        time.sleep(delay_s)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    text = target.read_text()
    first, rest = text.split("\n", 1)
    i = int(first.removeprefix("# version "))
    assert text == f"# version {i}\n" + (f"X{i % 10} 1\n" * 200_000)  # one complete version


# --- loading ------------------------------------------------------------------------------

def test_missing_store_means_defaults_and_is_created_on_first_set(tmp_path):
    target = tmp_path / "state" / "sysid1.parm"
    storage = ps.ParamStorage(target)
    store = ParamStore()
    assert storage.load_into(store) == []
    assert store.as_dict() == ParamStore().as_dict()
    assert not target.exists()
    assert storage.record("RTL_ALT", 3000.0)
    expected = ParamStore().as_dict()
    expected["RTL_ALT"] = 3000.0
    assert target.read_text() == ps.format_parm(expected)


def test_unknown_names_are_skipped_and_reported(tmp_path):
    target = tmp_path / "p.parm"
    target.write_text("# old firmware\nRTL_ALT 2500\nFOO_BAR 3\nWPNAV_SPEED,700\n")
    store = ParamStore()
    assert ps.ParamStorage(target).load_into(store) == ["FOO_BAR"]
    assert store.get("RTL_ALT") == 2500.0 and store.get("WPNAV_SPEED") == 700.0


@pytest.mark.parametrize("content", [
    "RTL_ALT 3000\nthis line is garbage\n",
    "RTL_ALT 30x0\n",
    "RTL_ALT 1\n",  # below the minimum of 200
    "RTL_ALT 3000\n\x00\x00garbage here\n",  # not a name: corruption, not "unknown"
    "",             # an empty file is never written by a save
    b"\xff\xfe\x00RTL",
])
def test_corrupt_store_is_refused_naming_the_file(tmp_path, content):
    target = tmp_path / "p.parm"
    (target.write_bytes if isinstance(content, bytes) else target.write_text)(content)
    store = ParamStore()
    store.set("ANGLE_MAX", 4000.0)
    before = store.as_dict()
    with pytest.raises(ps.ParamStoreError) as info:
        ps.ParamStorage(target).load_into(store)
    msg = str(info.value)
    assert str(target) in msg and "--no-param-store" in msg and ".bad" in msg
    assert store.as_dict() == before  # nothing applied
    assert target.read_bytes() == (content if isinstance(content, bytes) else content.encode())


def test_command_line_overrides_are_not_persisted(tmp_path):
    target = tmp_path / "p.parm"
    target.write_text("RTL_ALT 2500\n")
    storage = ps.ParamStorage(target)
    live = ParamStore()
    storage.load_into(live)
    live.set("ANGLE_MAX", 4500.0)       # as --param ANGLE_MAX=4500 would
    live.set("WPNAV_SPEED", 800.0)      # a PARAM_SET, recorded
    storage.record("WPNAV_SPEED", 800.0)
    saved = ParamStore()
    load_parm_file(target, saved)
    assert saved.get("RTL_ALT") == 2500.0 and saved.get("WPNAV_SPEED") == 800.0
    assert saved.get("ANGLE_MAX") == 3000.0  # default, not the command-line value


def test_failed_save_warns_and_does_not_raise(tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    warnings = []
    storage = ps.ParamStorage(blocker / "p.parm", warn=warnings.append)
    assert storage.record("RTL_ALT", 3000.0) is False
    assert warnings and "could not save parameters" in warnings[0]


def test_default_store_path(monkeypatch, tmp_path):
    assert ps.default_store_path(3, {"XDG_STATE_HOME": str(tmp_path)}) == \
        tmp_path / "fc-sim" / "sysid3.parm"
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert ps.default_store_path(1, {}) == \
        tmp_path / "home" / ".local" / "state" / "fc-sim" / "sysid1.parm"
    assert ps.default_store_path(1, {"XDG_STATE_HOME": "relative"}) == \
        tmp_path / "home" / ".local" / "state" / "fc-sim" / "sysid1.parm"


# --- the command line (start-up and run_sitl replaced, so nothing is started) ----------

class _NoPlant:
    def __init__(self, *_a, **_k):
        pass

    def abort(self):
        pass


@pytest.fixture
def captured(monkeypatch):
    import fcsim.sitl_run
    import fcsim.startup
    got = {}

    def fake_run_sitl(store, *args, param_storage=None, **kwargs):
        got["store"], got["storage"] = store, param_storage
        return 0
    monkeypatch.setattr(fcsim.sitl_run, "run_sitl", fake_run_sitl)
    monkeypatch.setattr(fcsim.startup, "open_ground", lambda *a, **k: fcsim.startup.Ground())
    monkeypatch.setattr(fcsim.startup, "PlantStart", _NoPlant)
    return got


def _cli(*args):
    from fcsim.cli import main
    return CliRunner().invoke(main, list(args))


def test_cli_precedence_defaults_store_params_file_param(tmp_path, captured):
    store_file = tmp_path / "store.parm"
    store_file.write_text("RTL_ALT 2500\nANGLE_MAX 4000\nWPNAV_SPEED 700\n")
    parm = tmp_path / "extra.parm"
    parm.write_text("ANGLE_MAX 4500\nWPNAV_SPEED 800\n")
    r = _cli("--param-store", str(store_file), "--params", str(parm), "--param", "WPNAV_SPEED=900",
             "--duration", "1")
    assert r.exit_code == 0, r.output
    s = captured["store"]
    assert (s.get("LAND_SPEED"), s.get("RTL_ALT"), s.get("ANGLE_MAX"), s.get("WPNAV_SPEED")) == \
        (50.0, 2500.0, 4500.0, 900.0)
    assert captured["storage"].path == store_file


def test_cli_corrupt_store_refuses_to_start(tmp_path, captured):
    bad = tmp_path / "store.parm"
    bad.write_text("RTL_ALT\n")
    r = _cli("--param-store", str(bad), "--duration", "1")
    assert r.exit_code != 0
    assert str(bad) in r.output and "--no-param-store" in r.output
    assert "store" not in captured  # never started
    r = _cli("--param-store", str(bad), "--no-param-store", "--duration", "1")
    assert r.exit_code == 0, r.output
    assert captured["storage"] is None
    assert captured["store"].as_dict() == ParamStore().as_dict()


def test_cli_default_store_path_follows_xdg_and_sysid(tmp_path, captured, monkeypatch):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert _cli("--sysid", "7", "--duration", "1").exit_code == 0
    assert captured["storage"].path == tmp_path / "fc-sim" / "sysid7.parm"
    assert not (tmp_path / "fc-sim").exists()  # loading never creates anything
