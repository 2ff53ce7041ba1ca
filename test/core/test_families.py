"""Scenario families: valid files, reproducible per seed, different across seeds, sized by n,
and hard in the way each family is meant to be."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from apf_multi.core.families import (
    DEFAULTS,
    FAMILIES,
    FamilyError,
    generate,
    header_for,
    to_yaml,
)
from apf_multi.core.geometry import obstacle_clearance_matrix
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario, parse_scenario_text
from apf_multi.errors import UsageError

SEEDS = range(6)


def _plain(value) -> bool:
    """Only what yaml.safe_dump writes without tags: no numpy scalars or tuples."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    return value is None or type(value) in (bool, int, float, str)


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_and_seed_gives_a_valid_scenario_file(family):
    for seed in SEEDS:
        data = generate(family, seed=seed)
        assert _plain(data), f"{family} seed {seed}: not plain YAML data"
        text = to_yaml(data, header_for(family, len(data["robots"]), seed, None))
        s = parse_scenario_text(text, f"<{family}-{seed}>")  # raises on anything invalid
        assert s.extras == {"family": family, "seed": seed}
        assert s.master_index == 0 and s.supervisor.enabled
        assert len(s.robots) == DEFAULTS[family]["n"]
        assert s.step == 0.05 and s.duration > 0
        assert 0.5 <= s.radii[0] <= 0.8 and np.all(s.limits.v_max <= 2.0)


@pytest.mark.parametrize("family", FAMILIES)
def test_goals_are_reachable_by_construction(family):
    """Goals keep out of other goals' robot repulsion and (but in a corridor) out of the
    obstacles' repulsion, so failures are the field's, not the generator's."""
    for seed in SEEDS:
        s = parse_scenario(generate(family, n=4 if family != "utrap" else 3, seed=seed))
        g = s.goals
        gap = np.linalg.norm(g[:, None] - g[None], axis=2) - s.radii[:, None] - s.radii[None]
        np.fill_diagonal(gap, np.inf)
        assert gap.min() >= s.gains.rho0_robot, (family, seed)
        if s.obstacles.count and family != "corridor":
            clear = obstacle_clearance_matrix(g, s.radii, s.obstacles)
            assert clear.min() >= s.gains.rho0_obstacle, (family, seed)
        starts = s.starts[:, :2]
        sep = (np.linalg.norm(starts[:, None] - starts[None], axis=2)
               - s.radii[:, None] - s.radii[None])
        np.fill_diagonal(sep, np.inf)
        assert sep.min() > 0.5, (family, seed)


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_scenario_and_seeds_differ(family):
    first = [generate(family, seed=s) for s in SEEDS]
    again = [generate(family, seed=s) for s in SEEDS]
    assert first == again
    assert [to_yaml(d) for d in first] == [to_yaml(d) for d in again]

    def geometry(d: dict) -> str:
        return yaml.safe_dump({k: d[k] for k in ("robots", "obstacles", "defaults")})

    assert len({geometry(d) for d in first}) == len(first)
    radii = {d["defaults"]["radius"] for d in first}
    assert len(radii) == len(first)  # robot size varies too, not only positions
    starts = np.array([d["robots"][0]["start"][:2] for d in first])
    assert np.ptp(starts, axis=0).max() > 0.2  # positions move by more than rounding
    if first[0]["obstacles"]:
        assert len({yaml.safe_dump(d["obstacles"]) for d in first}) == len(first)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_n_is_respected(family, n):
    if family == "corridor" and n < 2 or family == "antipodal" and n < 2:
        with pytest.raises(FamilyError, match="n must be"):
            generate(family, n=n)
        return
    s = parse_scenario(generate(family, n=n, seed=1))
    assert len(s.robots) == n
    assert s.names == [f"robot{i + 1}" for i in range(n)]
    assert [r.master for r in s.robots] == [True] + [False] * (n - 1)


def test_strategy_and_parameters_go_into_the_file():
    d = generate("corridor", seed=2, strategy="none", width=(3.0, 3.0), vortex=2.5)
    s = parse_scenario(d)
    assert s.supervisor.strategy == "none" and not s.supervisor.enabled
    assert s.supervisor.value("vortex") == 2.5
    walls = s.obstacles.polygons()  # one each side: inner faces at y = +-width / 2
    assert sorted(np.sign(p[:, 1].mean()) for p in walls) == [-1.0, 1.0]
    width = 2 * min(np.abs(p[:, 1]).min() for p in walls)
    assert width == pytest.approx(4 * s.radii[0] + 3.0, abs=2e-3)
    assert parse_scenario(generate("door", seed=2, strategy="vortex")).supervisor.enabled


@pytest.mark.parametrize("bad", [
    {"family": "maze"}, {"family": "door", "n": 0}, {"family": "door", "n": 65},
    {"family": "door", "n": 2.5}, {"family": "door", "seed": -1},
    {"family": "door", "seed": True}, {"family": "door", "wdith": 3.0},
])
def test_bad_requests_are_usage_errors(bad):
    with pytest.raises(UsageError):
        generate(**bad)


def test_scenario_command_writes_a_commented_valid_file():
    proc = subprocess.run(
        [sys.executable, "-m", "apf_multi.cli", "scenario", "door", "--n", "3", "--seed", "7",
         "--strategy", "vortex"], capture_output=True, text=True, timeout=60, check=True)
    head = proc.stdout.splitlines()[:3]
    assert all(line.startswith("#") for line in head)
    assert "family: door, n: 3, seed: 7, strategy: vortex" in head[0]
    s = parse_scenario_text(proc.stdout, "<stdout>")
    assert len(s.robots) == 3 and s.supervisor.strategy == "vortex"
    assert proc.stdout == to_yaml(generate("door", n=3, seed=7, strategy="vortex"),
                                  header_for("door", 3, 7, "vortex"))
    bad = subprocess.run([sys.executable, "-m", "apf_multi.cli", "scenario", "maze"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown family" in bad.stderr and not bad.stdout


def _outcome(family: str, seed: int, n: int | None = None) -> tuple[bool, dict]:
    s = parse_scenario(generate(family, n=n, seed=seed, strategy="none"))
    result = run(s, stop_on_deadlock=10.0)
    summary = result.summary().to_dict()
    return all(r["reached"] for r in summary["robots"].values()), summary


@pytest.mark.parametrize("family", ["corridor", "door", "utrap"])
def test_plain_field_is_trapped_in_a_good_fraction_of_seeds(family):
    """The families are hard for the plain APF (and not impossible, not always)."""
    outcomes = [_outcome(family, seed) for seed in range(12)]
    failures = sum(not ok for ok, _ in outcomes)
    assert 3 <= failures <= 12, f"{family}: plain APF failed {failures}/12"
    assert all(s["collisions"] == 0 for _, s in outcomes)


def test_one_robot_alone_passes_the_door():
    """The door is a two-robot problem: a single robot gets through it."""
    passed = sum(_outcome("door", seed, n=1)[0] for seed in range(10))
    assert passed >= 8


def test_utrap_robot_that_enters_the_cup_stays_at_its_bottom():
    for seed in range(12):
        ok, summary = _outcome("utrap", seed)
        if not ok:
            robot = summary["robots"]["robot1"]
            d = generate("utrap", seed=seed)
            start, goal = d["robots"][0]["start"], d["robots"][0]["goal"]
            assert robot["final_distance_to_goal"] < 0.8 * math.dist(start[:2], goal)
            assert robot["stuck_intervals"], "trapped robots are stuck, not wandering"
            return
    pytest.fail("no trapped utrap seed among the first 12")
