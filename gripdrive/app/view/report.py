"""The visit report: one self-contained HTML file (inline SVG plots, no script, nothing loaded from anywhere)
with what the run learned, how learning went, and the episode table, for the clinician's records."""

from __future__ import annotations

import html
import time
from typing import Any


def svg_plot(values: list[float], title: str, width: int = 520, height: int = 160) -> str:
    """A line plot of one value per episode, as inline SVG."""
    esc = html.escape
    if not values:
        return f'<p class="empty">{esc(title)}: no episodes yet</p>'
    top = max(max(values), 1.0)
    n = len(values)
    pad = 30
    xs = [pad + (width - 2 * pad) * (i / max(n - 1, 1)) for i in range(n)]
    ys = [height - pad - (height - 2 * pad) * (v / top) for v in values]
    points = " ".join(f"{x:.1f},{y:.1f}" for x, y in zip(xs, ys, strict=True))
    return (f'<figure><svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img" '
            f'aria-label="{esc(title)}"><rect width="100%" height="100%" fill="#fff" stroke="#ccc"/>'
            f'<polyline fill="none" stroke="#1f5fa8" stroke-width="2" points="{points}"/>'
            f'<text x="{pad}" y="16" font-size="12">{esc(title)} (max {top:g})</text>'
            f'<text x="{pad}" y="{height - 8}" font-size="11">episode 1</text>'
            f'<text x="{width - pad}" y="{height - 8}" font-size="11" text-anchor="end">episode {n}</text>'
            f"</svg></figure>")


def visit_report(now: dict[str, Any], history: dict[str, Any]) -> str:
    esc = html.escape
    run = history.get("run", {})
    beliefs = history.get("beliefs")
    rate = history.get("completion_rate")
    lines = [
        "<!doctype html><html><head><meta charset='utf-8'><title>gripdrive visit report</title>",
        "<style>body{font-family:sans-serif;margin:2em;color:#222}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}</style></head><body>",
        f"<h1>gripdrive visit report</h1><p>Written {esc(time.strftime('%Y-%m-%d %H:%M'))}; run "
        f"{esc(str(run.get('run_id')))} ({esc(str(run.get('agent')))} features, {esc(str(run.get('device')))} "
        f"device, started {esc(str(run.get('started')))}).</p>",
        f"<p>Episodes: {history.get('episodes_done', 0)}; completion rate: "
        f"{'-' if rate is None else f'{100 * rate:.0f} %'}; preference met (3 in a row, no press) by episode: "
        f"{esc(str(history.get('episodes_to_learn') or 'not yet'))}; presses so far: {now.get('presses_total')}.</p>",
        "<h2>What the hand has learned</h2>",
    ]
    if beliefs:
        n = history.get("grips", 0)
        lines.append("<table><tr><th>context</th>" + "".join(f"<th>grip {g + 1}</th>" for g in range(n))
                     + "<th>picks</th></tr>")
        for row in beliefs["contexts"]:
            pick = "tie" if row["pick"] is None else f"grip {row['pick'] + 1}"
            cells = "".join(f"<td>{q:.3f}</td>" for q in row["q"])
            lines.append(f"<tr><th>{esc(row['context'])}</th>{cells}<td>{pick}</td></tr>")
        lines.append("</table>")
    else:
        lines.append("<p>Not available (a log replay without the learner file).</p>")
    lines += ["<h2>Learning so far</h2>", svg_plot(history.get("presses_per_episode", []), "presses per episode"),
              svg_plot(history.get("steps_per_episode", []), "steps per episode"), "<h2>Episodes</h2>",
              "<table><tr><th>episode</th><th>object</th><th>grip</th><th>wanted</th><th>presses</th><th>steps</th>"
              "<th>outcome</th></tr>"]
    for r in history.get("episodes", []):
        grip = "-" if r.get("final_grip") is None else r["final_grip"] + 1
        wanted = "?" if r.get("preferred_grip") is None else r["preferred_grip"] + 1
        lines.append(f"<tr><td>{r['episode'] + 1}</td><td>{r['object'] + 1}</td><td>{grip}</td><td>{wanted}</td>"
                     f"<td>{r['presses']}</td><td>{r['steps']}</td><td>{esc(str(r['outcome']))}</td></tr>")
    lines.append("</table>")
    controls = history.get("controls", [])
    if controls:
        lines.append("<h2>Controls applied</h2><ul>")
        for c in controls:
            grip = "" if c.get("grip") is None else f"grip {c['grip'] + 1}"
            lines.append(f"<li>{esc(str(c.get('time')))} {esc(str(c.get('who')))}: {esc(str(c.get('action')))} "
                         f"{esc(str(c.get('context', '')))} {grip}</li>")
        lines.append("</ul>")
    lines.append("</body></html>")
    return "\n".join(lines)
