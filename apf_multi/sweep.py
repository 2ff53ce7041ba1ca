"""``apf-multi sweep``: every family x strategy x seed, headless, in parallel, resumable.

One run is one scenario of :mod:`apf_multi.core.families` (family, n, seed) with one escape
strategy (:mod:`apf_multi.core.strategies`), run by :func:`apf_multi.core.runner.run` with
``stop_on_deadlock=DEADLOCK_HOLD`` and summarised by :func:`apf_multi.core.metrics.summarize`.
Each run becomes one row of ``DIR/results.csv``; rows are appended as chunks of runs finish,
so an interrupted sweep keeps what finished and the same command resumes it (rows already
in the file, keyed by (family, n, strategy, seed), are not run again).

Columns of a row (0/1 for flags):

- ``success``: every robot came within ``control.goal_tolerance`` of its goal;
- ``deadlock``: not a success, and the run ended stuck: every robot still under way was
  stuck (slower than ``stuck.speed_fraction * v_max`` for ``DEADLOCK_HOLD`` s) so the run was
  stopped early, or the summary found a local minimum (all robots stuck at once);
- ``timeout``: neither: robots still moving (circling, oscillating) at the scenario's
  duration. ``success + deadlock + timeout = 1``;
- ``local_minimum``: the summary's flag as is (also set when a run recovered and succeeded);
- ``collision``: ``collisions > 0`` (contacts that begin, robot-robot or robot-obstacle);
- ``time_to_goal``: successful runs only: when the last robot arrived (the makespan), s;
- ``path_efficiency``: mean over the robots that arrived of straight-line start-goal
  distance / driven path length (1 is a straight line); empty if none arrived;
- ``min_separation``, ``min_clearance``: smallest robot-robot gap and robot-obstacle
  clearance, m; ``boosts``: steps with a boosted command; ``sim_time``: simulated seconds;
  ``wall_time``: seconds to generate, run and summarise it.

Then ``DIR/summary.csv`` and ``DIR/results.md`` give, per family x n x strategy, the rates
with 95 % Wilson score intervals and the means of time to goal and path efficiency over
the successful runs with 95 % Student-t intervals, and ``DIR/*.png`` plot them. Every run
that is not a success keeps its scenario in ``DIR/failures/`` (with a ``.gitignore``: they
are many): ``apf-multi run DIR/failures/FILE.yaml --bag DIR2`` replays and records it.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import signal
import sys
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from apf_multi.core.families import FAMILIES, family_parameters, generate, header_for, to_yaml
from apf_multi.errors import UsageError

DEADLOCK_HOLD = 10.0
"""Seconds every robot under way must stay stuck before a sweep run is ended as a deadlock
(twice ``stuck.window``, so ``random`` and ``virtual_obstacle`` get their chance first)."""

COLUMNS = (
    "family", "n", "strategy", "seed", "success", "deadlock", "timeout", "local_minimum",
    "collision", "collisions", "reached", "time_to_goal", "path_efficiency", "min_separation",
    "min_clearance", "boosts", "sim_time", "wall_time",
)
KEY = ("family", "n", "strategy", "seed")
Z95 = 1.959963984540054


class SweepError(UsageError):
    """A sweep that cannot start: bad family, strategy, count or results folder."""


# ---------------------------------------------------------------------------------------
# statistics


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (``(nan, nan)`` when ``n == 0``).

    Unlike the normal approximation it stays inside [0, 1] and is sensible at 0 % and 100 %.
    """
    if n <= 0:
        return math.nan, math.nan
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _t_two_sided(t: float, df: int) -> float:
    """P(|T| <= t) for Student's t with integer ``df`` (Abramowitz and Stegun 26.7.3-4)."""
    theta = math.atan(t / math.sqrt(df))
    c2 = math.cos(theta) ** 2
    if df % 2 == 1:
        total, term = 0.0, 1.0
        if df > 1:
            total = 1.0
            for k in range(1, (df - 3) // 2 + 1):
                term *= c2 * (2 * k) / (2 * k + 1)
                total += term
            total *= math.sin(theta) * math.cos(theta)
        return 2.0 / math.pi * (theta + total)
    total, term = 1.0, 1.0
    for k in range(1, (df - 2) // 2 + 1):
        term *= c2 * (2 * k - 1) / (2 * k)
        total += term
    return math.sin(theta) * total


def t_quantile(df: int, confidence: float = 0.95) -> float:
    """Two-sided Student-t critical value: ``P(|T| <= t) = confidence`` (bisection)."""
    if df < 1:
        raise ValueError(f"df must be at least 1, got {df}")
    lo, hi = 0.0, 1.0
    while _t_two_sided(hi, df) < confidence:
        hi *= 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if _t_two_sided(mid, df) < confidence:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def mean_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and its 95 % Student-t interval; ``nan`` where undefined (fewer than 2 values)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = math.fsum(values) / n
    if n == 1:
        return mean, math.nan, math.nan
    var = math.fsum((v - mean) ** 2 for v in values) / (n - 1)
    half = t_quantile(n - 1) * math.sqrt(var / n)
    return mean, mean - half, mean + half


# ---------------------------------------------------------------------------------------
# one run


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def run_one(family: str, n: int | None, seed: int, strategy: str,
            failures: Path | None = None) -> dict[str, str]:
    """Generate, run and summarise one scenario; the CSV row (strings) it gives."""
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import parse_scenario

    began = time.perf_counter()
    data = generate(family, n=n, seed=seed, strategy=strategy)
    scenario = parse_scenario(data, f"<{data['name']}>")
    result = run(scenario, stop_on_deadlock=DEADLOCK_HOLD)
    summary = result.summary().to_dict()
    robots = list(summary["robots"].values())
    success = all(r["reached"] for r in robots)
    ended_early = summary["sim_time"] < scenario.duration - 0.5 * scenario.step
    deadlock = not success and (ended_early or summary["local_minimum"])
    straight = [math.dist(r.start[:2], r.goal) for r in scenario.robots]
    ratios = [s / max(r["path_length"], s, 1e-9)
              for s, r in zip(straight, robots, strict=True) if r["reached"]]
    clearances = [r["min_obstacle_clearance"] for r in robots
                  if r["min_obstacle_clearance"] is not None]
    row = {
        "family": family, "n": len(scenario.robots), "strategy": strategy, "seed": seed,
        "success": int(success), "deadlock": int(deadlock),
        "timeout": int(not success and not deadlock),
        "local_minimum": int(summary["local_minimum"]),
        "collision": int(summary["collisions"] > 0), "collisions": summary["collisions"],
        "reached": sum(r["reached"] for r in robots),
        "time_to_goal": max(r["time_to_goal"] for r in robots) if success else None,
        "path_efficiency": math.fsum(ratios) / len(ratios) if ratios else None,
        "min_separation": summary["min_separation"],
        "min_clearance": min(clearances) if clearances else None,
        "boosts": summary["boosts"], "sim_time": summary["sim_time"],
    }
    if failures is not None and not success:
        outcome = "deadlock" if deadlock else "timeout"
        header = (header_for(family, row["n"], seed, strategy)
                  + f"\nSweep outcome: {outcome}, {row['reached']}/{row['n']} robots arrived,"
                  f" {row['collisions']} collisions, ended at {summary['sim_time']:.2f} s"
                  f" (stop_on_deadlock={DEADLOCK_HOLD:g} s).")
        (failures / f"{failure_stem(row)}.yaml").write_text(to_yaml(data, header),
                                                            encoding="utf-8")
    row["wall_time"] = time.perf_counter() - began
    return {k: _fmt(row[k]) if isinstance(row[k], float) or row[k] is None else str(row[k])
            for k in COLUMNS}


def failure_stem(row: dict) -> str:
    return f"{row['family']}_n{row['n']}_{row['strategy']}_s{row['seed']}"


@dataclass(frozen=True)
class Unit:
    """The runs of one scenario: (family, n, seed) with the strategies still to do."""

    family: str
    n: int
    seed: int
    strategies: tuple[str, ...]


def _run_units(job: tuple[list[Unit], str | None]) -> list[dict[str, str]]:
    units, failures = job
    folder = Path(failures) if failures else None
    return [run_one(u.family, u.n, u.seed, s, folder) for u in units for s in u.strategies]


def available_cores() -> int:
    """Cores this process may use (its CPU affinity where the OS reports it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool on Ctrl-C


# ---------------------------------------------------------------------------------------
# the results file


def read_results(path: Path) -> list[dict[str, str]]:
    """The complete rows of a results.csv (a torn last line from a kill is dropped)."""
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return []
        if tuple(header) != COLUMNS:
            raise SweepError(f"{path}: columns differ from this version's "
                             f"({','.join(COLUMNS)}); use a new --out folder")
        rows = [dict(zip(COLUMNS, r, strict=True)) for r in reader if len(r) == len(COLUMNS)]
    return [r for r in rows if r["success"] in ("0", "1")]


def _key(row: dict) -> tuple[str, str, str, str]:
    return tuple(str(row[k]) for k in KEY)  # type: ignore[return-value]


def _rewrite(path: Path, rows: list[dict[str, str]]) -> None:
    """Write ``rows`` atomically, so appending after a torn line starts on a clean one."""
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def _parse_list(text: str, allowed: Sequence[str], what: str) -> list[str]:
    if text.strip() == "all":
        return list(allowed)
    items = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in items if s not in allowed]
    if bad or not items:
        raise SweepError(f"unknown {what} {', '.join(bad) or repr(text)} "
                         f"(one of {', '.join(allowed)}, or all)")
    return list(dict.fromkeys(items))


def plan_units(families: Iterable[str], n: int | None, seeds: int, strategies: Sequence[str],
               done: set[tuple[str, str, str, str]]) -> list[Unit]:
    """The runs still to do, one unit per scenario."""
    units = []
    for family in families:
        count = int(family_parameters(family)["n"]) if n is None else n
        for seed in range(seeds):
            todo = tuple(s for s in strategies
                         if (family, str(count), s, str(seed)) not in done)
            if todo:
                units.append(Unit(family, count, seed, todo))
    return units


def _chunks(units: list[Unit], workers: int) -> Iterator[list[Unit]]:
    """Groups of units: few enough to amortise start-up, many enough to balance the load."""
    size = max(1, min(8, math.ceil(len(units) / (workers * 6))))
    for i in range(0, len(units), size):
        yield units[i : i + size]


def sweep_command(args: argparse.Namespace) -> int:
    """``apf-multi sweep FAMILY[,FAMILY|all] --strategies a,b|all --seeds N --out DIR``."""
    from apf_multi.core.strategies import names as strategy_names

    families = _parse_list(args.family, FAMILIES, "family")
    strategies = _parse_list(args.strategies, strategy_names(), "strategy")
    if args.seeds < 1:
        raise SweepError(f"--seeds must be at least 1, got {args.seeds}")
    workers = args.workers if args.workers is not None else available_cores()
    if workers < 1:
        raise SweepError(f"--workers must be at least 1, got {workers}")
    for family in families:  # a bad --n fails here, before any run
        generate(family, n=args.n, seed=0)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        failures = out / "failures"
        failures.mkdir(exist_ok=True)
        ignore = failures / ".gitignore"
        if not ignore.exists():
            ignore.write_text("# one scenario file per failed sweep run: regenerable, not "
                              "committed\n*\n!.gitignore\n", encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"{out}: cannot create the results folder ({exc})") from None
    path = out / "results.csv"
    rows = read_results(path)
    _rewrite(path, rows)
    units = plan_units(families, args.n, args.seeds, strategies, {_key(r) for r in rows})
    todo = sum(len(u.strategies) for u in units)
    print(f"sweep: {todo} runs to do ({len(rows)} already in {path}), {workers} workers",
          file=sys.stderr)
    interrupted = False
    began = time.perf_counter()
    try:
        _execute(units, workers, path, str(failures), todo)
    except KeyboardInterrupt:
        interrupted = True
    rows = read_results(path)
    elapsed = time.perf_counter() - began
    write_reports(rows, out, command=_command_line(args))
    if interrupted:
        print(f"sweep: interrupted after {elapsed:.0f} s; {len(rows)} runs kept in {path}; "
              "run the same command again to resume", file=sys.stderr)
        return 130
    print(f"sweep: {todo} runs in {elapsed:.1f} s ({todo / max(elapsed, 1e-9):.2f} runs/s); "
          f"results in {out / 'results.md'}", file=sys.stderr)
    return 0


def _command_line(args: argparse.Namespace) -> str:
    parts = ["apf-multi sweep", args.family, "--strategies", args.strategies,
             "--seeds", str(args.seeds)]
    if args.n is not None:
        parts += ["--n", str(args.n)]
    return " ".join(parts + ["--out", str(args.out)])


def _execute(units: list[Unit], workers: int, path: Path, failures: str, todo: int) -> None:
    """Run the units, appending each finished chunk's rows to ``path`` at once."""
    from tqdm import tqdm

    jobs = [(chunk, failures) for chunk in _chunks(units, workers)]
    with path.open("a", newline="", encoding="utf-8") as fh, \
            tqdm(total=todo, unit="run", file=sys.stderr, mininterval=0.5,
                 dynamic_ncols=True) as bar:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)

        def keep(rows: list[dict[str, str]]) -> None:
            writer.writerows(rows)
            fh.flush()
            bar.update(len(rows))

        if workers == 1 or len(jobs) == 1:
            for job in jobs:
                keep(_run_units(job))
            return
        import multiprocessing as mp

        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        pool = mp.get_context(method).Pool(workers, initializer=_ignore_sigint)
        try:
            for rows in pool.imap_unordered(_run_units, jobs):
                keep(rows)
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()


# ---------------------------------------------------------------------------------------
# summary, Markdown table and plots


RATES = ("success", "deadlock", "timeout", "collision")
MEANS = ("time_to_goal", "path_efficiency")
SUMMARY_COLUMNS = (
    "family", "n", "strategy", "runs",
    *(f"{r}{s}" for r in RATES for s in ("", "_lo", "_hi")),
    *(f"{m}{s}" for m in MEANS for s in ("", "_lo", "_hi", "_count")),
    "wall_time_mean",
)


def summarize_rows(rows: Iterable[dict[str, str]]) -> list[dict[str, float | int | str]]:
    """Per (family, n, strategy): rates with Wilson intervals, means with t intervals.

    Time to goal and path efficiency are averaged over the successful runs only.
    """
    from apf_multi.core.strategies import names as strategy_names

    groups: dict[tuple[str, int, str], list[dict[str, str]]] = defaultdict(list)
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


def _pct(entry: dict, rate: str) -> str:
    return (f"{100 * entry[rate]:.1f} [{100 * entry[rate + '_lo']:.1f}, "
            f"{100 * entry[rate + '_hi']:.1f}]")


def _mean(entry: dict, name: str, digits: int) -> str:
    mean, lo, hi = entry[name], entry[name + "_lo"], entry[name + "_hi"]
    if not math.isfinite(mean):
        return "n/a"
    if not math.isfinite(lo):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown(summary: list[dict], command: str = "") -> str:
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
                e = by.get((f, n, s))
                cell = "" if e is None else f"{100 * e['success']:.1f}"
                if e is not None and e["collision"] > 0:
                    cell += f" ({100 * e['collision']:.1f} coll.)"
                cells.append(cell)
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_reports(rows: list[dict[str, str]], out: Path, command: str = "") -> list[dict]:
    """summary.csv, results.md and the PNG plots of everything in results.csv."""
    summary = summarize_rows(rows)
    with (out / "summary.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        for e in summary:
            writer.writerow({k: _fmt(v, 6) if isinstance(v, float) else v for k, v in e.items()})
    (out / "results.md").write_text(markdown(summary, command), encoding="utf-8")
    if summary:
        plot_summary(summary, out)
    return summary


def plot_summary(summary: list[dict], out: Path) -> list[Path]:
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
    written = []

    def bars(ax, metric: str, scale: float, interval: str) -> None:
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

    def save(fig, legend_ax, anchor: float, name: str) -> None:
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
