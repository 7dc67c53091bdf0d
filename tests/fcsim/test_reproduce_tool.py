"""tools/reproduce_thesis.py --quick: writes the report with a row per case and valid PNGs."""
from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "reproduce_thesis.py"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PNG_NAMES = ("thesis_altitude.png", "thesis_yaw.png", "thesis_pitch.png", "thesis_roll.png",
             "thesis_rotor_speeds.png")


def _tool_module():
    spec = importlib.util.spec_from_file_location("reproduce_thesis", TOOL)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["reproduce_thesis"] = mod  # dataclasses look the module up by name
    spec.loader.exec_module(mod)
    return mod


def test_quick_run_writes_report_and_pngs(tmp_path):
    tool = _tool_module()
    out = tmp_path / "results"
    proc = subprocess.run([sys.executable, str(TOOL), "--quick", "--seed", "3", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "seed = 3" in proc.stdout
    for key in tool.QUICK_CASES:  # the uncertainty drawn for every case is printed
        assert re.search(rf"\b{re.escape(key)}\b.*ε = .*ρ = .*η = .*μ = ", proc.stdout), key

    md = out / "thesis_reproduction.md"
    assert md.is_file()
    text = md.read_text(encoding="utf-8")
    assert "**Seed:** 3" in text
    assert "2 %" in text and "0.25 rad" in text  # band stated; roll caption discrepancy noted
    rows = [ln for ln in text.splitlines() if ln.startswith("| `")]
    run_keys = {re.match(r"\| `([^`]+)`", ln).group(1) for ln in rows}
    assert run_keys == set(tool.QUICK_CASES)
    for key in tool.QUICK_CASES:
        # one row in every result table, plus one in the uncertainty table (index first there)
        n = sum(1 for ln in rows if ln.startswith(f"| `{key}` |"))
        assert n == len(tool.GROUPS), (key, n)
        assert re.search(rf"^\| \d+ \| `{re.escape(key)}` \|", text, re.M), key
    for ln in rows:  # every result row carries computed verdicts
        assert re.search(r"\b(beat|matched|missed)\b", ln), ln

    for name in PNG_NAMES:
        png = out / name
        assert png.is_file(), name
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 1000, name
        assert f"({name})" in text  # linked from the report
