"""The reports of a sweep: ``summary.csv``, ``results.md`` and the PNG plots.

Built from the rows of ``results.csv`` alone, so they can be redone at any time (a resumed
or interrupted sweep rewrites them from everything the file holds).
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from apf_multi.core.families import FAMILIES
from apf_multi.sweep.chunks import DEADLOCK_HOLD, Row, format_value, strategy_names
from apf_multi.sweep.stats import mean_interval, wilson_interval

RATES = ("success", "deadlock", "timeout", "collision")
MEANS = ("time_to_goal", "path_efficiency")
SUMMARY_COLUMNS = (
    "family", "n", "strategy", "runs",
    *(f"{r}{s}" for r in RATES for s in ("", "_lo", "_hi")),
    *(f"{m}{s}" for m in MEANS for s in ("", "_lo", "_hi", "_count")),
    "wall_time_mean",
)


Summary = list[dict[str, Any]]
"""One entry per (family, n, strategy), keyed by :data:`SUMMARY_COLUMNS`."""


def summarize_rows(rows: Iterable[Row]) -> Summary:
    """Per (family, n, strategy): rates with Wilson intervals, means with t intervals.

    Time to goal and path efficiency are averaged over the successful runs only.
    """
    groups: dict[tuple[str, int, str], list[Row]] = defaultdict(list)
    for row in rows:
        groups[(row["family"], int(row["n"]), row["strategy"])].append(row)
    fam_order = {f: i for i, f in enumerate(FAMILIES)}
    strat_order = {s: i for i, s in enumerate(strategy_names())}
    out = []
    for (family, n, strategy), group in sorted(
            groups.items(), key=lambda kv: (fam_order.get(kv[0][0], 99), kv[0][1],
                                            strat_order.get(kv[0][2], 99))):
        runs = len(group)
        entry: dict[str, float | int | str] = {"family": family, "n": n, "strategy": strategy,
                                               "runs": runs}
        for rate in RATES:
            k = sum(int(r[rate]) for r in group)
            lo, hi = wilson_interval(k, runs)
            entry.update({rate: k / runs, f"{rate}_lo": lo, f"{rate}_hi": hi})
        good = [r for r in group if r["success"] == "1"]
        for name in MEANS:
            values = [float(r[name]) for r in good if r[name] != ""]
            mean, lo, hi = mean_interval(values)
            entry.update({name: mean, f"{name}_lo": lo, f"{name}_hi": hi,
                          f"{name}_count": len(values)})
        entry["wall_time_mean"] = math.fsum(float(r["wall_time"]) for r in group) / runs
        out.append(entry)
    return out


def _pct(entry: dict[str, Any], rate: str) -> str:
    return (f"{100 * entry[rate]:.1f} [{100 * entry[rate + '_lo']:.1f}, "
            f"{100 * entry[rate + '_hi']:.1f}]")


def _mean(entry: dict[str, Any], name: str, digits: int) -> str:
    mean, lo, hi = entry[name], entry[name + "_lo"], entry[name + "_hi"]
    if not math.isfinite(mean):
        return "n/a"
    if not math.isfinite(lo):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown(summary: Summary, command: str = "") -> str:
    """The results table: one section per family and robot count, then a success pivot."""
    lines = ["# Sweep results", ""]
    if command:
        lines += [f"Produced by `{command}` (rerun to resume or extend).", ""]
    lines += [
        "Rates in % with 95 % Wilson intervals; time to goal (s, when the last robot "
        "arrived) and path efficiency (straight line / path, mean over robots) are means "
        "over the successful runs with 95 % Student-t intervals. success + deadlock + "
        "timeout = 100 %: a deadlock ended with every robot under way stuck, a timeout "
        f"with robots still moving at the duration. Deadlocked runs were stopped after "
        f"{DEADLOCK_HOLD:g} s stuck.", ""]
    header = ("| strategy | runs | success % | deadlock % | timeout % | collision % | "
              "time to goal s | path efficiency | wall s/run |")
    rule = "|" + "---|" * 9
    current = None
    for e in summary:
        group = (e["family"], e["n"])
        if group != current:
            current = group
            lines += ["", f"## {e['family']} (n = {e['n']})", "", header, rule]
        lines.append(
            f"| {e['strategy']} | {e['runs']} | {_pct(e, 'success')} | {_pct(e, 'deadlock')} "
            f"| {_pct(e, 'timeout')} | {_pct(e, 'collision')} | {_mean(e, 'time_to_goal', 1)} "
            f"| {_mean(e, 'path_efficiency', 3)} | {e['wall_time_mean']:.3f} |")
    groups = list(dict.fromkeys((e["family"], e["n"]) for e in summary))
    strategies = list(dict.fromkeys(e["strategy"] for e in summary))
    if groups:
        by = {(e["family"], e["n"], e["strategy"]): e for e in summary}
        lines += ["", "## Success rate (%) by family and strategy", "",
                  "| strategy | " + " | ".join(f"{f} (n={n})" for f, n in groups) + " |",
                  "|" + "---|" * (len(groups) + 1)]
        for s in strategies:
            cells = []
            for f, n in groups:
                found = by.get((f, n, s))
                cell = "" if found is None else f"{100 * found['success']:.1f}"
                if found is not None and found["collision"] > 0:
                    cell += f" ({100 * found['collision']:.1f} coll.)"
                cells.append(cell)
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_reports(rows: list[Row], out: Path, command: str = "") -> Summary:
    """summary.csv, results.md and the PNG plots of everything in results.csv."""
    summary = summarize_rows(rows)
    with (out / "summary.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        for e in summary:
            writer.writerow({k: format_value(v, 6) if isinstance(v, float) else v
                             for k, v in e.items()})
    (out / "results.md").write_text(markdown(summary, command), encoding="utf-8")
    if summary:
        plot_summary(summary, out)
    return summary


def plot_summary(summary: Summary, out: Path) -> list[Path]:
    """``rates.png`` (success/deadlock/timeout/collision per family, Wilson 95 % bars) and
    ``means.png`` (time to goal and path efficiency, error bars: t 95 %)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    groups = list(dict.fromkeys((e["family"], e["n"]) for e in summary))
    strategies = list(dict.fromkeys(e["strategy"] for e in summary))
    by = {(e["family"], e["n"], e["strategy"]): e for e in summary}
    colours = plt.get_cmap("tab10")
    width = 0.8 / max(len(strategies), 1)
    x = np.arange(len(groups))
    labels = [f"{f}\n(n={n})" for f, n in groups]
    written: list[Path] = []

    def bars(ax: Any, metric: str, scale: float, interval: str) -> None:
        for k, s in enumerate(strategies):
            vals, lo, hi = [], [], []
            for f, n in groups:
                e = by.get((f, n, s))
                v = e[metric] if e is not None else math.nan
                a = e[metric + "_lo"] if e is not None else math.nan
                b = e[metric + "_hi"] if e is not None else math.nan
                vals.append(v * scale)
                lo.append(max(v - a, 0.0) * scale if math.isfinite(a) else 0.0)
                hi.append(max(b - v, 0.0) * scale if math.isfinite(b) else 0.0)
            ax.bar(x + (k - (len(strategies) - 1) / 2) * width, vals, width, yerr=[lo, hi],
                   capsize=2, label=s, color=colours(k % 10), error_kw={"lw": 0.8})
        ax.set_xticks(x, labels)
        ax.grid(axis="y", alpha=0.3)
        ax.set_title(f"{metric.replace('_', ' ')} ({interval})")

    def save(fig: Any, legend_ax: Any, anchor: float, name: str) -> None:
        legend_ax.legend(ncol=min(len(strategies), 7), fontsize=8, loc="upper center",
                         bbox_to_anchor=(0.5, anchor))
        fig.tight_layout()
        written.append(out / name)
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)

    fig, axes = plt.subplots(4, 1, figsize=(max(8, 2.2 * len(groups) + 3), 14), sharex=True)
    for ax, metric in zip(axes, RATES, strict=True):
        bars(ax, metric, 100.0, "%, 95 % Wilson interval")
        top = max((e[metric + "_hi"] for e in summary), default=1.0)
        ax.set_ylim(0, 105 if metric != "collision" else max(5.0, 120 * top))
        ax.set_ylabel("%")
    save(fig, axes[0], 1.35, "rates.png")

    fig, axes = plt.subplots(2, 1, figsize=(max(8, 2.2 * len(groups) + 3), 8), sharex=True)
    bars(axes[0], "time_to_goal", 1.0, "s, successful runs, 95 % t interval")
    axes[0].set_ylabel("s")
    bars(axes[1], "path_efficiency", 1.0, "successful runs, 95 % t interval")
    axes[1].set_ylim(0, 1.05)
    save(fig, axes[0], 1.3, "means.png")
    return written
