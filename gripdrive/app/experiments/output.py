"""Writing experiment rows (CSV and JSON) and figures (PNG, matplotlib's Agg backend: headless)."""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .blocks import OUTCOME_FIELDS


def write_rows(rows: Sequence[dict[str, Any]], out_dir: Path, stem: str = "episodes") -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    with csv_path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=OUTCOME_FIELDS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in OUTCOME_FIELDS})
    json_path.write_text(json.dumps(list(rows), indent=1) + "\n", encoding="utf-8")
    return csv_path, json_path


def pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _caption(fig: Any, caption: str | None) -> None:
    """What the figure is of (seed, runs × episodes), under it: a figure copied out of its page still says."""
    if caption:
        fig.text(0.01, 0.01, caption, fontsize=7, color="#555", ha="left", va="bottom")


def bar_figure(path: Path, title: str, labels: Sequence[str], values: Sequence[float], ylabel: str,
               errors: Sequence[tuple[float, float]] | None = None, reference: float | None = None,
               caption: str | None = None) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=100)
    yerr = None
    if errors is not None:
        yerr = [[v - lo for v, (lo, _) in zip(values, errors, strict=True)],
                [hi - v for v, (_, hi) in zip(values, errors, strict=True)]]
    ax.bar(labels, values, yerr=yerr, capsize=4, color=["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3",
                                                         "#937860"][: len(labels)])
    if reference is not None:
        ax.axhline(reference, color="k", linestyle="--", linewidth=1, label="optimum")
        ax.legend()
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    fig.tight_layout(rect=(0, 0.04 if caption else 0, 1, 1))
    _caption(fig, caption)
    fig.savefig(path)
    plt.close(fig)
    return path


def grouped_figure(path: Path, title: str, groups: Sequence[str], series: Mapping[str, Sequence[float]],
                   ylabel: str, errors: Mapping[str, Sequence[tuple[float, float]]] | None = None,
                   caption: str | None = None) -> Path:
    """Bars per group and series, with 95 % intervals where ``errors`` has them; the legend sits under the
    axes, where it cannot cover a bar."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.8, 3.9), dpi=100)
    width = 0.8 / max(1, len(series))
    for i, (name, vals) in enumerate(series.items()):
        xs = [g + (i - (len(series) - 1) / 2) * width for g in range(len(groups))]
        yerr = None
        if errors is not None and name in errors:
            yerr = [[v - lo for v, (lo, _) in zip(vals, errors[name], strict=True)],
                    [hi - v for v, (_, hi) in zip(vals, errors[name], strict=True)]]
        ax.bar(xs, vals, width=width, label=name, yerr=yerr, capsize=3)
    ax.set_xticks(range(len(groups)), groups)
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=len(series), frameon=False, fontsize=8)
    fig.tight_layout(rect=(0, 0.04 if caption else 0, 1, 1))
    _caption(fig, caption)
    fig.savefig(path)
    plt.close(fig)
    return path
