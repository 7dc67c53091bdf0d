#!/usr/bin/env python3
"""A flight review page from a log: one self-contained HTML file (plotly's JavaScript inside
it, nothing fetched when it is opened) with interactive plots of the flight.

    python tools/review.py logs/00000001.BIN              # writes logs/00000001.html
    python tools/review.py flight.tlog --out review.html

The plots: the flown path over the plan; altitude against its target; roll, pitch and yaw
against their targets; the body rates against theirs; the adaptive estimates (and the
extension's, ABS_EFF 1); the motors' PWM with the mixer's saturation; the battery; the
estimator's innovation test ratios; the loop's timing; and, on the time axis of each,
the mode changes; then the mode changes and the messages as a table. A DataFlash log
(.bin) has all of them; a telemetry log (.tlog) what MAVLink carried (no estimates).
"""
from __future__ import annotations

import html
import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")   # before pymavlink is imported (a .tlog is MAVLink 2)

import click

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from dataflash.series import read_log  # noqa: E402,F401 (the tests read logs through it)

# (div id, title, series, [(column, label)], y axis title)
TIME_PLOTS = (
    ("altitude", "Altitude", "alt", [("alt", "altitude"), ("desired", "target"),
                                     ("baro", "barometer")], "m"),
    ("roll", "Roll", "att", [("roll", "roll"), ("roll_des", "target")], "deg"),
    ("pitch", "Pitch", "att", [("pitch", "pitch"), ("pitch_des", "target")], "deg"),
    ("yaw", "Yaw", "att", [("yaw", "yaw"), ("yaw_des", "target")], "deg (-180..180)"),
    ("rates", "Body rates", "rate", [("roll", "roll rate"), ("roll_des", "roll target"),
                                     ("pitch", "pitch rate"), ("pitch_des", "pitch target"),
                                     ("yaw", "yaw rate"), ("yaw_des", "yaw target")], "deg/s"),
    ("estimates", "Adaptive estimates", "est",
     [(c, c) for c in ("Eps", "Eps2", "Rho", "Eta", "Mu", "SigZ", "SigR", "SigP", "SigY",
                       "DstR", "DstP", "DstY")], "1/s, 1/s², ratio"),
    ("motors", "Motors and saturation", "motors", [(f"m{i}", f"motor {i}") for i in range(1, 5)],
     "PWM µs"),
    ("battery", "Battery", "batt", [("volt", "voltage V"), ("amp", "current A")], "V, A"),
    ("innovations", "Estimator innovation test ratios", "ekf",
     [("velocity", "velocity"), ("pos_horiz", "horizontal position"),
      ("pos_vert", "vertical position"), ("compass", "compass")], "ratio (1: at the gate)"),
    ("timing", "Loop timing", "loop", [("max_late_us", "worst lateness µs"),
                                       ("late_ticks", "ticks a period late")], "µs, count"),
)


def figures(series: dict) -> list[tuple[str, object]]:
    """(div id, plotly Figure) of every plot the log has data for."""
    import plotly.graph_objects as go
    figs = []
    path, plan = series.get("path"), series.get("plan")
    if path:
        f = go.Figure()
        f.add_trace(go.Scatter(x=path["lon"], y=path["lat"], mode="lines", name="flown"))
        if plan:
            f.add_trace(go.Scatter(x=plan["lon"], y=plan["lat"], mode="lines+markers+text",
                                   text=[str(s) for s in plan["seq"]], textposition="top center",
                                   name="plan"))
        f.update_layout(title="Path over the plan", xaxis_title="longitude, deg",
                        yaxis_title="latitude, deg", yaxis_scaleanchor="x")
        figs.append(("path", f))
    for div, title, name, cols, unit in TIME_PLOTS:
        s = series.get(name)
        if not s or not s["t"]:
            continue
        f = go.Figure()
        for col, label in cols:
            if col in s:
                y = s[col]
                if name == "att" and col.startswith("yaw"):   # no jump at north
                    y = [((v + 180.0) % 360.0) - 180.0 for v in y]
                f.add_trace(go.Scatter(x=s["t"], y=y, mode="lines", name=label))
        if div == "motors" and series.get("sat"):
            sat = series["sat"]
            f.add_trace(go.Scatter(x=sat["t"], y=[1000 + 1000 * v for v in sat["sat"]],
                                     mode="lines", name="mixer at a limit (2000: yes)",
                                     line={"dash": "dot"}))
        for t, mode in series.get("modes", []):
            f.add_vline(x=t, line_dash="dash", line_color="grey", annotation_text=mode,
                        annotation_position="top left")
        f.update_layout(title=title, xaxis_title="time from boot, s", yaxis_title=unit)
        figs.append((div, f))
    return figs


def page(series: dict, source: str) -> str:
    import plotly.offline
    figs = figures(series)
    parts = [fig.to_html(full_html=False, include_plotlyjs=False, div_id=f"plot-{div}",
                         config={"displaylogo": False}) for div, fig in figs]
    rows = [(t, "mode", m) for t, m in series.get("modes", [])] + [
        (t, "message", m) for t, m in series.get("messages", [])]
    table = "".join(f"<tr><td>{t:.2f}</td><td>{kind}</td><td>{html.escape(str(text))}</td></tr>"
                    for t, kind, text in sorted(rows, key=lambda r: r[0]))
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>Flight review: {html.escape(source)}</title>"
        f"<script type='text/javascript'>{plotly.offline.get_plotlyjs()}</script>"
        "<style>body{font-family:sans-serif;margin:1em 2em}"
        ".plot{height:380px}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}</style></head><body>"
        f"<h1>Flight review</h1><p>{html.escape(source)} ({series.get('format', '')}), "
        f"{len(figs)} plots.</p>"
        + "".join(f"<div class='plot'>{p}</div>" for p in parts)
        + "<h2>Modes and messages</h2><table><tr><th>time, s</th><th>what</th><th>text</th></tr>"
        + table + "</table></body></html>")


@click.command()
@click.argument("log", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="The page to write [default: the log's name with .html].")
def main(log: str, out: str | None) -> None:
    """Write LOG's flight review page (LOG: a DataFlash .bin or a MAVLink .tlog)."""
    try:
        series = read_log(log)
    except (ValueError, OSError) as exc:
        raise click.ClickException(str(exc)) from None
    target = Path(out) if out else Path(log).with_suffix(".html")
    target.write_text(page(series, Path(log).name), encoding="utf-8")
    click.echo(f"wrote {target}")


if __name__ == "__main__":
    main()
