"""The unit of sweep work: a chunk of runs, executed by :func:`run_chunk`, which returns rows.

A chunk is runs of one family, robot count and strategy over several seeds. Every engine
(the local pool, a Dask cluster) hands chunks to :func:`run_chunk` and nothing else, so how
the runs of a chunk are computed can change (a batched runner stepping the chunk's seeds as
one array, compiled kernels) without touching the scheduling: it must return one row per
seed, in the chunk's seed order, equal to what :func:`run_one` gives (``wall_time`` aside).

Rows are plain ``dict[str, str]`` keyed by :data:`COLUMNS` (what ``results.csv`` holds), so
they cross process and host boundaries as they are; failure scenario files are rebuilt from
a row by :func:`failure_yaml` where the results are kept, never written by a worker (a
cluster's workers do not share the results folder).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from apf_multi.core.families import family_parameters, generate, header_for, to_yaml

if TYPE_CHECKING:
    from apf_multi.core.runner import RunResult
    from apf_multi.core.scenario import Scenario

DEADLOCK_HOLD = 10.0
"""Seconds every robot under way must stay stuck before a sweep run is ended as a deadlock
(twice ``stuck.window``, so ``random`` and ``virtual_obstacle`` get their chance first)."""

COLUMNS = (
    "family", "n", "strategy", "seed", "success", "deadlock", "timeout", "local_minimum",
    "collision", "collisions", "reached", "time_to_goal", "path_efficiency", "min_separation",
    "min_clearance", "boosts", "sim_time", "wall_time",
)
KEY = ("family", "n", "strategy", "seed")

Row = dict[str, str]
"""One run's line of ``results.csv``: every column of :data:`COLUMNS` as its CSV text."""
RunKey = tuple[str, str, str, str]
"""(family, n, strategy, seed) as text: what identifies a run in ``results.csv``."""

MAX_CHUNK_ROBOT_RUNS = 512
"""Upper bound on seeds x robots of one chunk. A chunk's runs step together as one batch
(:func:`apf_multi.core.runner.run_batch`), and the bigger the batch the less a run costs
(its step's fixed cost is shared: measured here with ``run_chunk`` on 2-robot door runs of
``none`` and ``paper``, 20 runs/s of one core at 64 seeds and 32 at 256); its traces cost
memory (a 256-seed ``paper_safe`` chunk peaked at 0.5 GB), and an interrupted sweep loses
at most a chunk in flight: 256 seeds of 2 robots, 64 of 8."""


def strategy_names() -> tuple[str, ...]:
    """Every escape strategy a sweep can run, in report order: each registered strategy
    (with the braking governor, the default) and ``paper-ungoverned``, the paper's algorithm
    as the paper states it (:func:`apf_multi.core.families.strategy_label`)."""
    from apf_multi.core.families import UNGOVERNED
    from apf_multi.core.strategies import names

    return ("paper" + UNGOVERNED, *names())


def run_key(row: Row) -> RunKey:
    """The key of a row (what resumption and de-duplication compare)."""
    return (row["family"], row["n"], row["strategy"], row["seed"])


def format_value(x: object, digits: int = 4) -> str:
    """A value as CSV text: floats to ``digits`` significant digits, None/nan/inf empty."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


@dataclass(frozen=True)
class Chunk:
    """Runs of ``family`` with ``n`` robots under ``strategy``, one per seed of ``seeds``."""

    family: str
    n: int
    strategy: str
    seeds: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.seeds)

    def label(self) -> str:
        """Short, unique within a sweep: names the chunk in logs and cluster task keys."""
        return f"{self.family}-n{self.n}-{self.strategy}-s{self.seeds[0]}+{len(self.seeds)}"


def _scenario(family: str, n: int | None, seed: int, strategy: str) -> Scenario:
    from apf_multi.core.scenario import parse_scenario

    data = generate(family, n=n, seed=seed, strategy=strategy)
    return parse_scenario(data, f"<{data['name']}>")


def run_one(family: str, n: int | None, seed: int, strategy: str) -> Row:
    """Generate, run and summarise one scenario; its row of ``results.csv``."""
    from apf_multi.core.runner import run

    began = time.perf_counter()
    scenario = _scenario(family, n, seed, strategy)
    result = run(scenario, stop_on_deadlock=DEADLOCK_HOLD)
    row = _row(family, seed, strategy, scenario, result)
    row["wall_time"] = time.perf_counter() - began
    return {k: format_value(row[k]) for k in COLUMNS}


def _row(family: str, seed: int, strategy: str, scenario: Scenario, result: RunResult
         ) -> dict[str, object]:
    """A run's row (every column but ``wall_time``) from its result."""
    summary = result.summary()
    robots = list(summary.robots.values())
    success = all(r.reached for r in robots)
    ended_early = summary.sim_time < scenario.duration - 0.5 * scenario.step
    deadlock = not success and (ended_early or summary.local_minimum)
    straight = [math.dist(r.start[:2], r.goal) for r in scenario.robots]
    ratios = [s / max(r.path_length, s, 1e-9)
              for s, r in zip(straight, robots, strict=True) if r.reached]
    clearances = [r.min_obstacle_clearance for r in robots
                  if r.min_obstacle_clearance is not None]
    times = [r.time_to_goal for r in robots if r.time_to_goal is not None]
    return {
        "family": family, "n": len(scenario.robots), "strategy": strategy, "seed": seed,
        "success": int(success), "deadlock": int(deadlock),
        "timeout": int(not success and not deadlock),
        "local_minimum": int(summary.local_minimum),
        "collision": int(summary.collisions > 0), "collisions": summary.collisions,
        "reached": sum(r.reached for r in robots),
        "time_to_goal": max(times) if success else None,
        "path_efficiency": math.fsum(ratios) / len(ratios) if ratios else None,
        "min_separation": summary.min_separation,
        "min_clearance": min(clearances) if clearances else None,
        "boosts": summary.boosts, "sim_time": summary.sim_time,
    }


def run_chunk(chunk: Chunk) -> list[Row]:
    """The rows of every run of ``chunk``, in its seed order.

    The one function every engine executes. The chunk's runs step together as one batch
    (:func:`apf_multi.core.runner.run_batch`: each run's numbers are those it has alone, so
    every row equals :func:`run_one`'s, ``wall_time`` aside: here each run's share of the
    chunk's wall time).
    """
    from apf_multi.core.runner import run_batch

    began = time.perf_counter()
    scenarios = [_scenario(chunk.family, chunk.n, seed, chunk.strategy) for seed in chunk.seeds]
    results = run_batch(scenarios, stop_on_deadlock=DEADLOCK_HOLD)
    rows = [_row(chunk.family, seed, chunk.strategy, scenario, result)
            for seed, scenario, result in zip(chunk.seeds, scenarios, results, strict=True)]
    share = (time.perf_counter() - began) / max(len(rows), 1)
    return [{k: format_value(share if k == "wall_time" else row[k]) for k in COLUMNS}
            for row in rows]


# ---------------------------------------------------------------------------------------
# planning


def robot_count(family: str, n: int | None) -> int:
    """The robots a run of ``family`` has: ``n``, or the family's default."""
    return int(family_parameters(family)["n"]) if n is None else n


def default_chunk_seeds(runs: int, slots: int, robots: int = 2) -> int:
    """Seeds per chunk: about :data:`CHUNKS_PER_SLOT` chunks per worker slot (to balance
    uneven run times), at most :data:`MAX_CHUNK_ROBOT_RUNS` over ``robots`` (the most
    robots a run of the sweep has)."""
    cap = max(1, MAX_CHUNK_ROBOT_RUNS // max(robots, 1))
    return max(1, min(cap, math.ceil(runs / max(slots * CHUNKS_PER_SLOT, 1))))


CHUNKS_PER_SLOT = 3
"""Chunks a sweep is cut into per worker slot. Fewer, bigger chunks cost less a run (a
chunk steps as one batch until its longest run ends: 2-robot door runs of ``paper``, 50
seeds a chunk, cost 1.4x what they cost at 100), more balance the workers' ends (a worker
idles at most about one chunk at the end); three where it was six, so the 900 runs of
``bench_sweep.py`` are nine chunks of 100 seeds, not eighteen of 50."""


def plan_chunks(families: Iterable[str], n: int | None, seeds: int,
                strategies: Sequence[str], done: set[RunKey], size: int) -> list[Chunk]:
    """The runs not in ``done``, as chunks of at most ``size`` seeds.

    Seed blocks come first and strategies within them, so whatever part of a sweep has
    finished covers every strategy on the same seeds. The blocks are as even as ``size``
    allows (100 seeds at 75: two of 50, not 75 and 25): a chunk's runs step as one batch,
    and a small batch costs more a run.
    """
    if size < 1:
        raise ValueError(f"a chunk holds at least one seed, got size {size}")
    blocks = math.ceil(seeds / size) if seeds > 0 else 0
    bounds = [seeds * k // blocks for k in range(blocks + 1)]
    chunks = []
    for family in families:
        count = robot_count(family, n)
        for first, stop in zip(bounds, bounds[1:], strict=False):
            block = range(first, stop)
            for strategy in strategies:
                todo = tuple(s for s in block
                             if (family, str(count), strategy, str(s)) not in done)
                if todo:
                    chunks.append(Chunk(family, count, strategy, todo))
    return chunks


# ---------------------------------------------------------------------------------------
# failures and code identity


def failure_stem(row: Row) -> str:
    """File name (without ``.yaml``) of a failed run's scenario."""
    return f"{row['family']}_n{row['n']}_{row['strategy']}_s{row['seed']}"


def failure_yaml(row: Row) -> str:
    """The scenario of a failed run (regenerated: families are deterministic per seed), with
    a header saying how it ended, ready for ``apf-multi run FILE --bag DIR``."""
    family, n, seed, strategy = row["family"], int(row["n"]), int(row["seed"]), row["strategy"]
    outcome = "deadlock" if row["deadlock"] == "1" else "timeout"
    header = (header_for(family, n, seed, strategy)
              + f"\nSweep outcome: {outcome}, {row['reached']}/{n} robots arrived,"
              f" {row['collisions']} collisions, ended at {row['sim_time']} s"
              f" (stop_on_deadlock={DEADLOCK_HOLD:g} s).")
    return to_yaml(generate(family, n=n, seed=seed, strategy=strategy), header)


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """What decides a row: a hash of this package's source and the numpy version.

    Workers of a cluster must give the rows this machine would; comparing fingerprints
    catches a host with another version installed before its rows are mixed in.
    """
    import numpy

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256(f"numpy {numpy.__version__}\n".encode())
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
