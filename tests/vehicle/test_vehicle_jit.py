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
