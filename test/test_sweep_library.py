"""The typed sweep library: chunks (the unit of work), the results writer, run_sweep."""

from __future__ import annotations

from pathlib import Path

import pytest

from apf_multi.sweep import (
    COLUMNS,
    Chunk,
    SweepError,
    SweepProgress,
    SweepSpec,
    code_fingerprint,
    plan_chunks,
    read_results,
    run_chunk,
    run_one,
    run_sweep,
)
from apf_multi.sweep.chunks import default_chunk_seeds
from apf_multi.sweep.engines import run_chunk_checked
from apf_multi.sweep.results import ResultsWriter, prepare_folder


def without_wall_time(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items() if k != "wall_time"}


def test_run_chunk_gives_run_one_rows_in_seed_order():
    chunk = Chunk("door", 2, "paper", (3, 0, 5))
    rows = run_chunk(chunk)
    assert [r["seed"] for r in rows] == ["3", "0", "5"]
    assert all(tuple(r) == COLUMNS for r in rows)
    assert [without_wall_time(r) for r in rows] == [
        without_wall_time(run_one("door", 2, s, "paper")) for s in (3, 0, 5)]


def test_plan_chunks_covers_what_is_missing_seed_blocks_first():
    done = {("door", "2", "none", "1"), ("door", "2", "paper", "4")}
    chunks = plan_chunks(["door"], None, 5, ["none", "paper"], done, size=2)
    assert chunks == [Chunk("door", 2, "none", (0,)), Chunk("door", 2, "paper", (0,)),
                      Chunk("door", 2, "none", (2,)), Chunk("door", 2, "paper", (1, 2)),
                      Chunk("door", 2, "none", (3, 4)), Chunk("door", 2, "paper", (3,))]
    runs = {(c.strategy, s) for c in chunks for s in c.seeds}
    assert len(runs) == sum(len(c) for c in chunks) == 2 * 5 - len(done)
    # blocks as even as the size allows: 100 seeds at 75 are two of 50, not 75 and 25
    even = plan_chunks(["door"], None, 100, ["none"], set(), size=75)
    assert [c.seeds for c in even] == [tuple(range(50)), tuple(range(50, 100))]
    assert [len(c) for c in plan_chunks(["door"], None, 10, ["none"], set(), size=3)] == [
        2, 3, 2, 3]


def test_chunks_hold_more_seeds_of_fewer_robots_and_about_three_per_worker():
    assert default_chunk_seeds(4500, 2, robots=2) == 256  # a big sweep: the cap
    assert default_chunk_seeds(4500, 2, robots=8) == 64
    assert default_chunk_seeds(4500, 2, robots=1000) == 1
    assert default_chunk_seeds(900, 2, robots=2) == 150  # 900 runs / (2 workers x 3)
    assert default_chunk_seeds(5, 4) == 1


def test_the_writer_keeps_each_run_once_and_writes_failures(tmp_path):
    prepare_folder(tmp_path)
    path = tmp_path / "results.csv"
    rows = run_chunk(Chunk("utrap", 1, "none", (0, 1, 2)))
    with ResultsWriter(path, kept=[]) as writer:
        assert writer.add(rows[:2]) == 2
        assert writer.add(rows) == 1  # the first two again: not written twice
        assert writer.repeated == 2
    # ResultsWriter appends: the header is rewrite_results' job, so read the lines directly
    lines = path.read_text().splitlines()
    assert len(lines) == 3
    failed = sorted(f"utrap_n1_none_s{r['seed']}.yaml" for r in rows if r["success"] == "0")
    assert sorted(p.name for p in (tmp_path / "failures").glob("*.yaml")) == failed


def test_a_worker_with_other_code_refuses_to_run():
    chunk = Chunk("door", 2, "none", (0,))
    assert run_chunk_checked(chunk, code_fingerprint())[0]["seed"] == "0"
    with pytest.raises(SweepError, match="other apf_multi code"):
        run_chunk_checked(chunk, "0" * 16)


def test_run_sweep_reports_progress_and_returns_what_it_did(tmp_path):
    events: list[SweepProgress] = []
    spec = SweepSpec(("corridor",), ("none", "vortex_follow"), 3, tmp_path / "res", workers=1,
                     chunk_seeds=2)
    result = run_sweep(spec, events.append)
    assert result.status == "complete" and result.todo == result.done == result.rows == 6
    assert result.engine == "1 local process" and result.results == spec.out / "results.csv"
    assert [e.done for e in events] == [0, 1, 2, 4, 6]  # chunks of 1, 1, 2, 2 runs (even)
    assert {(e.todo, e.kept) for e in events} == {(6, 0)}
    assert len(read_results(result.results)) == 6
    assert {e["strategy"] for e in result.summary} == {"none", "vortex_follow"}
    again = run_sweep(spec, events.append)
    assert (again.todo, again.done, again.rows) == (0, 0, 6)
    assert events[-1] == SweepProgress(0, 0, 6, "1 local process", spec.out / "results.csv")


@pytest.mark.parametrize(("options", "message"), [
    ({"families": ("maze",)}, "unknown family maze"),
    ({"strategies": ("teleport",)}, "unknown strategy teleport"),
    ({"seeds": 0}, "--seeds must be at least 1"),
    ({"workers": 0}, "--workers must be at least 1"),
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, "--workers is for local runs"),
    ({"chunk_seeds": 0}, "chunk_seeds must be at least 1"),
    ({"scheduler": "nowhere"}, "not a Dask scheduler address"),
])
def test_a_bad_spec_is_refused_before_anything_runs(tmp_path, options, message):
    spec = SweepSpec(**{"families": ("door",), "strategies": ("none",), "seeds": 1,
                        "out": tmp_path / "res", **options})
    with pytest.raises(SweepError, match=message):
        run_sweep(spec)
    assert not Path(tmp_path / "res" / "results.csv").exists() or not read_results(
        tmp_path / "res" / "results.csv")
