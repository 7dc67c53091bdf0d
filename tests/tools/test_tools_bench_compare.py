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


def test_comparison_is_the_median_of_paired_ratios(monkeypatch):
    """The host's speed drifts between pairs: each pair's ratio cancels it. Best-of-each
    would say 0.95x here (190 against 200), each tree's median 0.98x; the pairs say the
    trees are alike (ratios 0.98, 1.04, 0.95, 1.02: median 1.00). Which tree runs first
    alternates; a lower-is-better row (4, seconds) takes base / this."""
    import types
    sys.path.insert(0, str(ROOT / "tools"))
    import bench_compare as bc
    from bench_common import Bench

    order = []
    runs = {}

    def one(tree, row, sim_s):
        who = "this" if tree == bc.ROOT else "base"
        order.append(who)
        return next(runs[who])

    monkeypatch.setattr(bc, "one", one)
    monkeypatch.setattr(bc, "subprocess", types.SimpleNamespace(
        run=lambda *a, **k: types.SimpleNamespace(stdout="abc1234\n")))

    def compare(row, base, this):
        runs.update(base=iter(base), this=iter(this))
        order.clear()
        monkeypatch.setattr(bc, "ROWS", (row,))
        b = Bench(quick=True)
        bc.bench_compare(b, "HEAD", 0.1, repeat=4)
        return b.rows["C" + row]

    r = compare("1b", [100, 50, 200, 80], [98, 52, 190, 81.6])
    assert r.result.startswith("1.00x as good (median of the ratios of 4 alternating pairs")
    assert "best run this tree 190, abc1234 200" in r.result
    assert r.status == "met"
    assert order == ["base", "this", "this", "base", "base", "this", "this", "base"]
    r = compare("1b", [100] * 4, [80, 90, 96, 99])           # a real regression: 0.93x
    assert r.status == "missed" and r.result.startswith("0.93x")
    r = compare("4", [0.70, 0.80, 0.60, 0.90, 0.7, 0.7, 0.7, 0.7],   # seconds: lower is better
                [0.63, 0.72, 0.54, 0.81, 0.63, 0.63, 0.63, 0.63])   # 10 % faster each pair
    assert r.result.startswith("1.11x as good (median of the ratios of 8 alternating pairs")
    assert "best run this tree 0.54, abc1234 0.6" in r.result and r.status == "met"
