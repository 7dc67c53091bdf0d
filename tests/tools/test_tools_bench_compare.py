"""tools/bench_compare.py: one measurement of another tree in a child process (no timing checks)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "bench_compare.py"


def _measure(row: str, tree: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(TOOL), "--measure", row, "--tree", str(tree),
                           "--sim-s", "0.2"], cwd=tree, capture_output=True, text=True,
                          timeout=300)


def test_child_measures_the_tree_it_is_given():
    r = _measure("5c", ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    us = float(r.stdout.strip().splitlines()[-1])
    assert 0.0 < us < 1e4                  # µs per vehicle-step, some positive figure
    r = _measure("1a", ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout.strip().splitlines()[-1]) > 1.0    # × real time


def test_a_tree_without_the_project_is_an_error_not_a_figure(tmp_path):
    r = _measure("5c", tmp_path)
    # (the editable install would otherwise measure this tree under the other's name)
    assert r.returncode != 0 and "holds no fc package" in r.stderr
