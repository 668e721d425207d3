"""The batch report: PNG plots of each metric against each swept parameter, and ``report.html``.

A parameter with a single value among the complete runs gets no plot.

For a swept parameter ``p`` and a metric ``m`` of object ``o``, the runs are grouped by the value
of ``p`` and by the values of the other swept parameters (one line per such combination); each
point is the mean over the group's seeds (replicates) with an error bar of one standard
deviation (none with one seed). Failed runs are left out. ``report.html`` holds the table of
runs and the plots embedded as data URIs: one file that opens in a browser without a server.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from fusion.plots import save_figure
from sim.batch.runone import METRICS
from sim.batch.store import ResultStore

#: Metrics plotted (``observations`` and ``nodes_scored`` are in the table only).
PLOTTED = ("rmse_rel", "within_2sigma", "nees", "coverage")
_LABELS = {"rmse_rel": "RMSE / mean truth", "within_2sigma": "fraction within 2 sigma",
           "nees": "NEES", "coverage": "upper-hemisphere coverage"}


def _key(v: Any) -> str:
    return json.dumps(v) if not isinstance(v, str) else v


def _number(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _stats(values: list[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return mean, std


def plot_metric(runs: list[dict], objects: dict[str, dict[str, dict]], param: str,
                metric: str, swept: list[str], path: Path) -> Path | None:
    """One PNG: ``metric`` against ``param``, a panel per object, a line per other-values combo.

    Returns None when no complete run has the metric.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({n for per in objects.values() for n in per})
    others = [p for p in swept if p != param and p != "seed"]
    xs_all = []
    for r in runs:
        if _key(r["params"][param]) not in map(_key, xs_all):
            xs_all.append(r["params"][param])
    numeric = all(_number(x) is not None for x in xs_all)
    xs_sorted = sorted(xs_all, key=lambda x: _number(x)) if numeric else xs_all
    pos = {_key(x): (_number(x) if numeric else i) for i, x in enumerate(xs_sorted)}
    fig, axes = plt.subplots(1, max(1, len(names)),
                             figsize=(max(5.5, 4.2 * len(names)), 3.8), squeeze=False)
    drawn = False
    for ax, name in zip(axes[0], names, strict=False):
        groups: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
        for r in runs:
            v = objects.get(r["key"], {}).get(name, {}).get(metric)
            if v is None or not math.isfinite(v):
                continue
            label = ", ".join(f"{o.split('.')[-1]}={_key(r['params'][o])}" for o in others)
            groups[label][_key(r["params"][param])].append(float(v))
        for label, per_x in groups.items():
            pts = sorted((pos[x], *_stats(vals), len(vals)) for x, vals in per_x.items())
            if not pts:
                continue
            x, m, s, _ = zip(*pts, strict=True)
            ax.errorbar(x, m, yerr=s, marker="o", capsize=3, label=label or None)
            drawn = True
        ax.set_title(name)
        ax.set_xlabel(param)
        ax.set_ylabel(_LABELS.get(metric, metric))
        nums = [_number(x) for x in xs_sorted]
        if numeric and min(nums) > 0 and max(nums) >= 10 * min(nums):
            ax.set_xscale("log")
        if numeric and len(nums) <= 12:  # ticks at the swept values only
            ax.set_xticks(nums, [f"{v:g}" for v in nums])
            ax.minorticks_off()
        if not numeric:
            ax.set_xticks(range(len(xs_sorted)), [_key(x) for x in xs_sorted], rotation=20)
        if any(groups) and others:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle(f"{_LABELS.get(metric, metric)} vs {param}\n(mean ± 1 sd over seeds)",
                 fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=90)


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_report(out: str | Path, keys: list[str] | None = None) -> Path:
    """Write ``plots/METRIC_vs_PARAM.png`` and ``report.html`` into a batch folder.

    Parameters
    ----------
    out : path-like
        The batch folder (with ``results.sqlite``).
    keys : list of str, optional
        The runs to report (default: every run in the database).

    Returns
    -------
    Path
        ``report.html``.
    """
    out = Path(out)
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    with ResultStore(out / "results.sqlite") as store:
        meta = store.meta()
        runs = store.runs(keys)
        header, rows = store.wide(keys)
        objects: dict[str, dict[str, dict]] = defaultdict(dict)
        for o in store.objects():
            objects[o["key"]][o["object"]] = o
    swept = list(meta.get("swept", []))
    complete = [r for r in runs if r["status"] == "complete"]
    pngs = []
    for param in swept:
        if param == "seed" or len({_key(r["params"][param]) for r in complete}) < 2:
            continue  # one value: nothing varies along it
        for metric in PLOTTED:
            safe = param.replace(".", "_").replace("/", "_")
            p = plot_metric(complete, objects, param, metric, swept,
                            plots / f"{metric}_vs_{safe}.png")
            if p is not None:
                pngs.append(p)
    counts = {s: sum(r["status"] == s for r in runs) for s in ("complete", "failed", "pending",
                                                               "running")}
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>angprof batch {html.escape(str(meta.get('sweep', '')))}</title>",
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse;"
        "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "tr.failed{background:#fdd}img{max-width:100%;margin:0.5em 0}</style></head><body>",
        f"<h1>Batch {html.escape(str(meta.get('sweep', '')))}</h1>",
        f"<p>Sweep file {html.escape(str(meta.get('sweep_file', '')))}, angprof "
        f"{html.escape(str(meta.get('version', '')))}; {len(runs)} runs: "
        + ", ".join(f"{n} {s}" for s, n in counts.items() if n) + ".</p>",
        f"<p>Swept: {html.escape(', '.join(swept))}. Metrics per object: "
        f"{', '.join(METRICS)}.</p>",
        "<h2>Plots</h2>",
    ]
    for p in pngs:
        data = base64.b64encode(p.read_bytes()).decode()
        parts.append(f"<div><img alt='{html.escape(p.stem)}' src='data:image/png;base64,{data}'>"
                     "</div>")
    if not pngs:
        parts.append("<p>No complete run with metrics to plot.</p>")
    shown = [i for i, h in enumerate(header) if h not in ("version", "started", "finished")]
    parts.append("<h2>Runs</h2><table><tr>"
                 + "".join(f"<th>{html.escape(header[i])}</th>" for i in shown) + "</tr>")
    status_col = header.index("status")
    for row in rows:
        cls = " class='failed'" if row[status_col] == "failed" else ""
        parts.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(_fmt(row[i]))}</td>"
                                            for i in shown) + "</tr>")
    parts.append("</table></body></html>")
    path = out / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
