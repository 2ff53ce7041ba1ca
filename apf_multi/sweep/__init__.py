"""``apf-multi sweep``: every family x strategy x seed, headless, in parallel, resumable.

:func:`run_sweep` runs a :class:`SweepSpec` on this machine's cores or on a Dask cluster
(``scheduler="tcp://HOST:PORT"``) and returns a :class:`SweepResult`; progress goes to a
callback. Modules: :mod:`~apf_multi.sweep.chunks` (the unit of work and its one function,
:func:`run_chunk`), :mod:`~apf_multi.sweep.engines` (where chunks run),
:mod:`~apf_multi.sweep.results` (``results.csv``), :mod:`~apf_multi.sweep.reports`
(summary, table, plots), :mod:`~apf_multi.sweep.stats` (intervals).

One run is one scenario of :mod:`apf_multi.core.families` (family, n, seed) with one escape
strategy (:mod:`apf_multi.core.strategies`), run by :func:`apf_multi.core.runner.run` with
``stop_on_deadlock=DEADLOCK_HOLD`` and summarised by :func:`apf_multi.core.metrics.summarize`.
Each run becomes one row of ``DIR/results.csv``; rows are appended as chunks of runs finish,
so an interrupted sweep (Ctrl-C, a lost cluster) keeps what finished and the same command
resumes it (rows already in the file, keyed by (family, n, strategy, seed), are not run
again).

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

from apf_multi.sweep.chunks import (
    COLUMNS,
    DEADLOCK_HOLD,
    KEY,
    Chunk,
    Row,
    code_fingerprint,
    failure_yaml,
    plan_chunks,
    run_chunk,
    run_one,
    strategy_names,
)
from apf_multi.sweep.driver import (
    SweepProgress,
    SweepResult,
    SweepSpec,
    parse_names,
    run_sweep,
)
from apf_multi.sweep.engines import ClusterError, DaskEngine, LocalEngine, available_cores
from apf_multi.sweep.reports import markdown, summarize_rows, write_reports
from apf_multi.sweep.results import SweepError, read_results
from apf_multi.sweep.stats import mean_interval, t_quantile, wilson_interval

__all__ = [
    "COLUMNS", "DEADLOCK_HOLD", "KEY", "Chunk", "ClusterError", "DaskEngine", "LocalEngine",
    "Row", "SweepError", "SweepProgress", "SweepResult", "SweepSpec", "available_cores",
    "code_fingerprint", "failure_yaml", "markdown", "mean_interval", "parse_names",
    "plan_chunks", "read_results", "run_chunk", "run_one", "run_sweep", "strategy_names",
    "summarize_rows", "t_quantile", "wilson_interval", "write_reports",
]
