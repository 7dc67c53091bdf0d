"""Smoke test of tools/bench.py --quick: it runs end to end and writes every row (no timing checks)."""
import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "tools" / "bench.py"


def _rows():
    spec = importlib.util.spec_from_file_location("bench_under_test", BENCH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # dataclasses look their module up there
    try:
        spec.loader.exec_module(mod)
    finally:
        del sys.modules[spec.name]
    return mod.ROWS


def test_quick_run_writes_every_row(tmp_path):
    out = tmp_path / "bench.md"
    r = subprocess.run([sys.executable, str(BENCH), "--quick", "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    md = out.read_text()
    for heading in ("## Machine", "## Results", "## Where the time goes per tick",
                    "| # | measurement | result | target | met? | how |"):
        assert heading in md
    for field in ("| CPU |", "| cores |", "| Python |", "| numpy |", "| date |", "Load average"):
        assert field in md
    rows = _rows()
    assert len(rows) >= 20
    table = [line for line in md.splitlines() if line.startswith("| ")]
    for key in rows:
        line = next((ln for ln in table if ln.startswith(f"| {key} |")), None)
        assert line is not None, f"row {key} missing"
        assert "not measured" not in line and "| error |" not in line, line
    # every targeted row states met or missed
    for key in ("1a", "1b", "2a", "3a", "3d", "3e", "4", "5c", "8", "9a", "9c"):
        line = next(ln for ln in table if ln.startswith(f"| {key} |"))
        assert "| met |" in line or "| missed |" in line, line
    rotorpy = next(ln for ln in table if ln.startswith("| 7 |"))
    if importlib.util.find_spec("rotorpy") is None:   # the optional 'rotorpy' extra
        assert "| skipped |" in rotorpy
    else:
        assert "| measured |" in rotorpy and "RotorPy " in rotorpy and "ratio " in rotorpy
    assert "Targets in this run: met " in md
    assert md.count("### ") >= 2          # the two profiles
    assert "--quick" in md
