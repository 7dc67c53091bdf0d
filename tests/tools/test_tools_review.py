"""tools/review.py: the flight review page of a real flight's logs (fc-sim's .BIN and its
.tlog), opened in a real headless browser (Debian's chromium through selenium and
chromedriver): every plot rendered with data, nothing fetched from the network, no error
in the browser's console."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import review  # noqa: E402

FLIGHT = [{"t": 0.5, "cmd": "mode", "mode": "GUIDED"}, {"t": 2.0, "cmd": "arm"},
          {"t": 2.5, "cmd": "takeoff", "alt": 4.0}, {"t": 8.0, "cmd": "goto", "ned": [4, 3, -4]},
          {"t": 14.0, "cmd": "land"}]
PLOTS = ("path", "altitude", "roll", "pitch", "yaw", "rates", "estimates", "motors",
         "battery", "innovations", "timing")


@pytest.fixture(scope="module")
def flight_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("flight")
    scen = d / "flight.json"
    scen.write_text(json.dumps(FLIGHT))
    out = subprocess.run([sys.executable, "-m", "fcsim.cli", "--no-param-store", "--speedup",
                          "0", "--duration", "30", "--scenario", str(scen), "--gcs",
                          "udpout:127.0.0.1:9", "--bin-dir", str(d / "logs"), "--tlog",
                          str(d / "flight.tlog")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    (bin_log,) = sorted((d / "logs").glob("*.BIN"))
    return bin_log, d / "flight.tlog"


def _driver():
    if shutil.which("chromium") is None or shutil.which("chromedriver") is None:
        pytest.skip("Debian's chromium and chromium-driver are not installed (.ci/run installs "
                    "them)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1300,1000"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)


def _check_in_browser(page: Path, expected: tuple[str, ...]) -> None:
    from selenium.webdriver.support.ui import WebDriverWait
    driver = _driver()
    try:
        driver.get(page.as_uri())
        WebDriverWait(driver, 30).until(lambda d: d.execute_script(
            "return document.querySelectorAll('.js-plotly-plot').length") == len(expected))
        shown = driver.execute_script("""
            return Array.from(document.querySelectorAll('.js-plotly-plot')).map(el => [
                el.id, el.data.length,
                el.data.reduce((n, t) => n + (t.x || []).filter(v => v !== null).length, 0),
                el.querySelectorAll('.main-svg .scatterlayer .trace').length]);""")
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    finally:
        driver.quit()
    assert [s[0] for s in shown] == [f"plot-{p}" for p in expected]
    for div, traces, points, drawn in shown:
        assert traces > 0 and points > 10 and drawn == traces, (div, traces, points, drawn)
    assert errors == [], errors


def test_the_review_page_of_a_dataflash_log_renders_every_plot(flight_logs, tmp_path):
    bin_log, _ = flight_logs
    page = tmp_path / "review.html"
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "review.py"), str(bin_log),
                        "--out", str(page)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    text = page.read_text()
    # self-contained: plotly's script inside, nothing loaded from elsewhere
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=|@import", text)
    assert "Disarming motors" in text and "GUIDED" in text and "LAND" in text
    _check_in_browser(page, PLOTS)


def test_the_review_page_of_a_telemetry_log(flight_logs, tmp_path):
    _, tlog = flight_logs
    series = review.read_log(tlog)
    assert series["format"] == "MAVLink telemetry log" and len(series["att"]["t"]) > 50
    assert [m for _, m in series["modes"]][:2] == ["STABILIZE", "GUIDED"]
    page = tmp_path / "tlog.html"
    page.write_text(review.page(series, tlog.name), encoding="utf-8")
    _check_in_browser(page, ("path", "altitude", "roll", "pitch", "yaw", "rates", "motors",
                             "battery", "innovations", "timing"))


def test_the_tool_refuses_what_is_not_a_log(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello")
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "review.py"), str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "neither a DataFlash log" in r.stderr
    assert not (tmp_path / "notes.html").exists()
