"""``apf-multi sweep``: rows, reports, interruption and resumption, and the interval math."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from apf_multi.core.scenario import load_scenario
from apf_multi.sweep import (
    COLUMNS,
    mean_interval,
    read_results,
    strategy_names,
    summarize_rows,
    t_quantile,
    wilson_interval,
)

CLI = [sys.executable, "-m", "apf_multi.cli"]


def sweep(out: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, "sweep", *args, "--out", str(out)], capture_output=True,
                          text=True, timeout=timeout)


def ctrl_c_default() -> None:
    """In the child: SIGINT raises KeyboardInterrupt even when this test runs in a
    background job (whose shell made SIGINT ignored, a disposition children inherit)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def rows_of(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def keys(rows) -> list[tuple[str, ...]]:
    return [(r["family"], r["n"], r["strategy"], r["seed"]) for r in rows]


# ---------------------------------------------------------------------------------------
# interval math against published values


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [
    (8, 10, 0.4902, 0.9433),  # Wilson (1927) / Newcombe (1998) method 3, 95 %
    (0, 10, 0.0, 0.2775),
    (10, 10, 0.7225, 1.0),
    (81, 263, 0.2553, 0.3662),  # Newcombe 1998, table I example
    (1, 29, 0.0061, 0.1718),
])
def test_wilson_interval_matches_published_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)


def test_wilson_interval_of_nothing_is_undefined():
    lo, hi = wilson_interval(0, 0)
    assert lo != lo and hi != hi  # nan


@pytest.mark.parametrize(("df", "t"), [
    (1, 12.7062), (2, 4.3027), (3, 3.1824), (4, 2.7764), (9, 2.2622), (10, 2.2281),
    (29, 2.0452), (30, 2.0423), (100, 1.9840), (499, 1.9647),
])
def test_t_quantile_matches_the_table(df, t):
    assert t_quantile(df) == pytest.approx(t, abs=1e-4)


def test_mean_interval():
    mean, lo, hi = mean_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    half = 2.776445 * (2.5 ** 0.5) / (5 ** 0.5)
    assert (mean, lo, hi) == pytest.approx((3.0, 3.0 - half, 3.0 + half), abs=1e-5)
    assert mean_interval([2.0])[0] == 2.0 and mean_interval([2.0])[1] != mean_interval([2.0])[1]
    assert all(x != x for x in mean_interval([]))


def test_summary_of_hand_made_rows():
    base = {c: "" for c in COLUMNS} | {"family": "door", "n": "2", "strategy": "paper",
                                       "deadlock": "0", "timeout": "0", "collision": "0",
                                       "wall_time": "0.1"}
    rows = [base | {"seed": str(i), "success": "1", "time_to_goal": str(t),
                    "path_efficiency": "0.8"} for i, t in enumerate([10.0, 20.0, 30.0])]
    rows.append(base | {"seed": "3", "success": "0", "deadlock": "1", "collision": "1"})
    (entry,) = summarize_rows(rows)
    assert entry["runs"] == 4 and entry["success"] == 0.75
    assert (entry["success_lo"], entry["success_hi"]) == pytest.approx(wilson_interval(3, 4))
    assert entry["deadlock"] == 0.25 and entry["collision"] == 0.25
    assert entry["time_to_goal"] == 20.0 and entry["time_to_goal_count"] == 3
    half = 4.302653 * 10.0 / 3 ** 0.5
    assert entry["time_to_goal_lo"] == pytest.approx(20.0 - half, abs=1e-4)


# ---------------------------------------------------------------------------------------
# end to end through the command line


def test_small_sweep_end_to_end(tmp_path):
    out = tmp_path / "res"
    proc = sweep(out, "utrap,door", "--strategies", "none,paper", "--seeds", "3",
                 "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(out)
    assert sorted(keys(rows)) == sorted(
        (f, n, s, str(seed)) for f, n in (("utrap", "1"), ("door", "2"))
        for s in ("none", "paper") for seed in range(3))
    for r in rows:
        assert int(r["success"]) + int(r["deadlock"]) + int(r["timeout"]) == 1
        assert (r["time_to_goal"] != "") == (r["success"] == "1")
        assert float(r["wall_time"]) > 0 and float(r["sim_time"]) > 0
        assert r["collision"] == str(int(int(r["collisions"]) > 0))
    md = (out / "results.md").read_text()
    assert "## utrap (n = 1)" in md and "## door (n = 2)" in md
    assert md.count("| none | 3 |") == 2 and md.count("| paper | 3 |") == 2
    with (out / "summary.csv").open(newline="") as fh:
        summary = list(csv.DictReader(fh))
    assert len(summary) == 4 and {s["runs"] for s in summary} == {"3"}
    assert (out / "rates.png").stat().st_size > 1000 and (out / "means.png").exists()
    failed = [r for r in rows if r["success"] == "0"]
    kept = sorted(p.name for p in (out / "failures").glob("*.yaml"))
    assert kept == sorted(f"{r['family']}_n{r['n']}_{r['strategy']}_s{r['seed']}.yaml"
                          for r in failed)
    assert (out / "failures" / ".gitignore").read_text().splitlines()[-2:] == ["*",
                                                                               "!.gitignore"]
    if failed:  # a failure file reruns as is
        scenario = load_scenario(out / "failures" / kept[0])
        assert scenario.extras["family"] in ("utrap", "door")
        assert "Sweep outcome" in (out / "failures" / kept[0]).read_text()


def test_rerun_only_does_the_missing_runs(tmp_path):
    out = tmp_path / "res"
    args = ("corridor", "--strategies", "none,vortex", "--seeds", "4", "--workers", "1")
    assert sweep(out, *args).returncode == 0
    complete = rows_of(out)
    assert len(complete) == 8
    assert sweep(out, *args).returncode == 0  # nothing to do: the file is unchanged
    assert rows_of(out) == complete
    # keep five rows, then a line torn by a kill mid-write
    text = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(text[:6]) + "corridor,2,vortex,3,0,1")
    proc = sweep(out, *args)
    assert proc.returncode == 0, proc.stderr
    assert "3 runs to do (5 already" in proc.stderr
    again = rows_of(out)
    assert len(again) == 8 and len(set(keys(again))) == 8
    assert again[:5] == complete[:5]  # untouched, wall times included: not run again
    by_key = {k: r for k, r in zip(keys(complete), complete, strict=True)}
    for k, r in zip(keys(again), again, strict=True):  # same outcomes as the first time
        assert {c: v for c, v in r.items() if c != "wall_time"} == {
            c: v for c, v in by_key[k].items() if c != "wall_time"}


def test_interrupt_keeps_finished_runs_and_resume_completes(tmp_path):
    out = tmp_path / "res"
    args = ("clutter", "--strategies", "all", "--seeds", "16", "--workers", "2")
    proc = subprocess.Popen([*CLI, "sweep", *args, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=ctrl_c_default)
    deadline = time.monotonic() + 60
    results = out / "results.csv"
    try:
        while time.monotonic() < deadline:  # wait for the first finished chunk
            if results.exists() and len(read_results(results)) >= 1:
                break
            if proc.poll() is not None:
                pytest.fail(f"sweep ended early: {proc.communicate()[1]}")
            time.sleep(0.05)
        else:
            pytest.fail("no results within 60 s")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "resume" in err
    kept = read_results(results)
    total = 16 * len(strategy_names())  # every strategy (and paper-ungoverned) x 16 seeds
    assert 1 <= len(kept) < total
    assert (out / "results.md").exists()  # the report covers what finished
    done = set(keys(kept))
    proc2 = sweep(out, *args, timeout=300)
    assert proc2.returncode == 0, proc2.stderr
    assert f"{total - len(kept)} runs to do ({len(kept)} already" in proc2.stderr
    final = rows_of(out)
    assert len(final) == total and len(set(keys(final))) == total
    assert done <= set(keys(final))


def test_one_worker_and_two_workers_agree(tmp_path):
    args = ("antipodal", "--strategies", "none,random", "--seeds", "3", "--n", "3")
    assert sweep(tmp_path / "a", *args, "--workers", "1").returncode == 0
    assert sweep(tmp_path / "b", *args, "--workers", "2").returncode == 0

    def table(out):
        return sorted(tuple(v for c, v in r.items() if c != "wall_time") for r in rows_of(out))

    assert table(tmp_path / "a") == table(tmp_path / "b")
    assert {r["n"] for r in rows_of(tmp_path / "a")} == {"3"}


@pytest.mark.parametrize(("args", "message"), [
    (("door", "--strategies", "paper,teleport", "--seeds", "2"), "unknown strategy teleport"),
    (("maze", "--seeds", "2"), "unknown family maze"),
    (("door", "--seeds", "0"), "--seeds must be at least 1"),
    (("door", "--seeds", "2", "--workers", "0"), "--workers must be at least 1"),
    (("corridor", "--seeds", "2", "--n", "1"), "n must be an integer"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message):
    proc = sweep(tmp_path / "res", *args)
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_a_foreign_results_file_is_refused(tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    (out / "results.csv").write_text("a,b,c\n1,2,3\n")
    proc = sweep(out, "door", "--seeds", "1")
    assert proc.returncode == 2 and "columns differ" in proc.stderr
    assert (out / "results.csv").read_text() == "a,b,c\n1,2,3\n"
