"""vehicle.jit: the kernels' cache check."""


def test_kernel_cache_warm_needs_every_entry_asked(tmp_path, monkeypatch):
    """A first run interrupted while compiling leaves some kernels uncached: fc-sim then
    says it compiles (and flies the python path meanwhile) rather than staying silent."""
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    assert not jit.kernel_cache_warm()
    (tmp_path / "tick.fly_position-198.py311.nbi").write_bytes(b"")
    (tmp_path / "tick.fly_position-198.py311.1.nbc").write_bytes(b"")
    assert jit.kernel_cache_warm() and jit.kernel_cache_warm(("tick.fly_position",))
    assert not jit.kernel_cache_warm(("tick.fly_position", "ekf.ekf_tick"))
    (tmp_path / "ekf.ekf_tick-216.py311.nbi").write_bytes(b"")
    assert jit.kernel_cache_warm(("tick.fly_position", "ekf.ekf_tick"))


def _loader_run(jit, tmp_path, child, entries=("tick.fly_position",)):
    """Run a background_loader with ``child`` to the end; what the target saw."""
    seen = {}

    def target():
        out = tmp_path / "child.txt"
        seen["child"] = out.read_text().split() if out.exists() else None
    t = jit.background_loader(target, "test-loader", child, entries)
    t.start()
    t.join(120)
    assert not t.is_alive()
    return seen


def test_a_cold_cache_compiles_in_a_child_at_idle_priority_before_the_load(tmp_path,
                                                                            monkeypatch):
    """The compile of a first run happens in another interpreter (not holding this one's
    GIL while the loop flies the python path), at the lowest priority, into this process's
    cache folder; then the thread's own load runs (and finds the cache filled)."""
    import os
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    child = ("import os, vehicle.jit as j\n"
             f"open({str(tmp_path / 'child.txt')!r}, 'w').write("
             "f'{os.getpid()} {os.sched_getscheduler(0)} {j.cache_dir()}')")
    seen = _loader_run(jit, tmp_path, child)
    pid, policy, folder = seen["child"]
    assert int(pid) != os.getpid()
    assert int(policy) == os.SCHED_IDLE
    assert folder == str(tmp_path)


def test_several_compiles_run_in_children_side_by_side(tmp_path, monkeypatch):
    """A first run's compiles (the laws, the filter) run in a child each, at the same time,
    so a machine with free cores does them in parallel: each child here waits for the
    other's mark, which only the two running together can give."""
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)

    def child(me, other):
        return ("import os, time\n"
                f"open({str(tmp_path / me)!r}, 'w').write(str(os.getpid()))\n"
                "t = time.monotonic()\n"
                f"while not os.path.exists({str(tmp_path / other)!r}):\n"
                "    if time.monotonic() - t > 30: raise SystemExit('ran alone')\n"
                "    time.sleep(0.01)\n")
    jit.compile_in_child((child("a", "b"), child("b", "a")), timeout_s=60)
    assert (tmp_path / "a").read_text() != (tmp_path / "b").read_text()


def test_a_failing_child_among_several_is_reported_after_all_ended(tmp_path, monkeypatch):
    import pytest
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    slow = ("import time; time.sleep(0.5)\n"
            f"open({str(tmp_path / 'slow')!r}, 'w').write('done')")
    with pytest.raises(RuntimeError, match="exit 3"):
        jit.compile_in_child(("raise SystemExit(3)", slow), timeout_s=60)
    assert (tmp_path / "slow").read_text() == "done"


def test_one_deadline_bounds_all_the_children_and_kills_those_left(tmp_path, monkeypatch):
    """timeout_s is for the whole compile, not for each child in turn: three children
    that would sleep 30 s each are stopped about 3 s after the start, all of them."""
    import os
    import time

    import pytest
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    sleeper = "import os, time; open(%r + str(os.getpid()), 'w'); time.sleep(30)"
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="longer than 3 s"):
        jit.compile_in_child(tuple(sleeper % str(tmp_path / "pid") for _ in range(3)),
                             timeout_s=3.0)
    assert time.monotonic() - t0 < 20                 # 90 s with a bound per child in turn
    pids = [int(p.name[3:]) for p in tmp_path.glob("pid*")]
    assert len(pids) == 3                             # all three had started
    for pid in pids:                                  # every child is gone (reaped)
        assert not os.path.exists(f"/proc/{pid}")


def test_a_child_writing_much_does_not_stall_while_another_is_waited_for(tmp_path,
                                                                        monkeypatch):
    """A child that prints more than a pipe holds (64 KB) while the first child is still
    waited for ends on its own: its output goes to a file, not a pipe nobody reads yet."""
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    first = ("import os, time\n"
             f"while not os.path.exists({str(tmp_path / 'talked')!r}): time.sleep(0.01)\n")
    talker = ("import sys\nsys.stdout.write('x' * 1_000_000); sys.stdout.flush()\n"
              f"open({str(tmp_path / 'talked')!r}, 'w')\n")
    jit.compile_in_child((first, talker), timeout_s=30)   # a pipe would stall both: timeout
    assert (tmp_path / "talked").exists()


def test_a_compile_child_ends_with_the_process_that_started_it(tmp_path):
    """fc-sim (or its plant) stopped by its PID while a first run compiles: the compile
    children end with it instead of compiling on as orphans."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from sitl.process import alive
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    pid_file = tmp_path / "child.pid"
    child = (f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); "
             "time.sleep(120)")
    parent = subprocess.Popen([sys.executable, "-c",
                               f"import sys; sys.path.insert(0, {root!r})\n"
                               "import vehicle.jit as j\n"
                               f"j._cache_dir = __import__('pathlib').Path({str(tmp_path)!r})\n"
                               f"j.compile_in_child({child!r})"])
    try:
        deadline = time.monotonic() + 60
        while not (pid_file.exists() and pid_file.read_text()):
            assert time.monotonic() < deadline and parent.poll() is None
            time.sleep(0.05)
        child_pid = int(pid_file.read_text())
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if not alive(child_pid):   # gone, or a zombie waiting for whoever adopted it
                break
            time.sleep(0.05)
        else:
            os.kill(child_pid, signal.SIGKILL)
            raise AssertionError("the compile child outlived its parent")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_a_warm_cache_runs_no_child(tmp_path, monkeypatch):
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    (tmp_path / "tick.fly_position-198.py311.nbi").write_bytes(b"")
    (tmp_path / "tick.fly_position-198.py311.1.nbc").write_bytes(b"")
    child = f"open({str(tmp_path / 'child.txt')!r}, 'w').write('ran')"
    assert _loader_run(jit, tmp_path, child)["child"] is None


def test_a_failing_child_leaves_the_compile_to_the_thread(tmp_path, monkeypatch, capsys):
    import vehicle.jit as jit
    monkeypatch.setattr(jit, "cache_dir", lambda: tmp_path)
    seen = _loader_run(jit, tmp_path, "raise SystemExit('no compiler here')")
    assert seen["child"] is None                     # the target ran all the same
    err = capsys.readouterr().err
    assert "compiling in a child failed (exit 1): no compiler here" in err
    assert "compiling in this process instead" in err


def _fresh(code, cwd):
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, cwd=cwd)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_lean_numba_import_leaves_out_scipy_and_yaml_and_unmarks_them(tmp_path):
    """fc-sim's processes import numba without scipy (its version check) and PyYAML (its
    config file); afterwards both import as usual. The plain import loads both (what the
    lean one saves), and yaml is loaded as before when numba's config file is there."""
    import os
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    probe = ("import sys; sys.path.insert(0, %r)\n"
             "import vehicle.jit as j\n"
             "LEAN\n"
             "j.import_numba()\n"
             "print('scipy' in sys.modules, 'yaml' in sys.modules)\n"
             "import scipy, yaml\n"
             "print(scipy.__name__, yaml.__name__)\n") % root
    assert _fresh(probe.replace("LEAN", "j.lean_numba_import()"), tmp_path) == [
        "False", "False", "scipy", "yaml"]
    assert _fresh(probe.replace("LEAN", "pass"), tmp_path)[:2] == ["True", "True"]
    (tmp_path / ".numba_config.yaml").write_text("# numba's own config file\n")
    assert _fresh(probe.replace("LEAN", "j.lean_numba_import()"), tmp_path)[:2] == [
        "False", "True"]
