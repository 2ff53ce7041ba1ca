"""Scenario families: valid files, reproducible per seed, different across seeds, sized by n,
and hard in the way each family is meant to be."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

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
REPO = Path(__file__).resolve().parents[2]


def _plain(value) -> bool:
    """Only what yaml.safe_dump writes without tags: no numpy scalars or tuples."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    return value is None or type(value) in (bool, int, float, str)


GENERATED = tuple(f for f in FAMILIES if f not in ("case1", "case2"))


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
        assert s.duration > 0 and s.step <= 0.05


@pytest.mark.parametrize("family", GENERATED)
def test_generated_files_carry_no_gains_so_the_scale_free_defaults_apply(family):
    data = generate(family, seed=1)
    assert not {"gains", "control", "stuck", "step", "duration"} & set(data)
    assert set(data["supervisor"]) == {"enabled", "strategy", "seed"}


def test_sizes_span_the_widened_ranges():
    """Radius 0.2-2 m (log-uniform) with matching speeds; walls 10-150 m; cups 2-15 m."""
    radii = [generate("clutter", seed=s)["defaults"]["radius"] for s in range(40)]
    assert min(radii) < 0.35 and max(radii) > 1.2 and all(0.2 <= r <= 2.0 for r in radii)
    for s in range(10):
        d = generate("door", seed=s)["defaults"]
        nominal = 2.0 * d["radius"] ** 0.5
        assert 0.8 * nominal - 1e-3 <= d["v_max"] <= 1.2 * nominal + 1e-3

    def wall_span(family: str, seed: int) -> float:
        s = parse_scenario(generate(family, seed=seed))
        xs = np.concatenate([poly[:, 0] for poly in s.obstacles.polygons()])
        return float(np.ptp(xs))

    doors = [wall_span("door", s) for s in range(8)] + [wall_span("long_door", s)
                                                        for s in range(8)]
    assert min(doors) >= 10.0 - 1e-6 and max(doors) <= 150.0 + 1e-6 and max(doors) > 100.0
    depths = [wall_span("utrap", s) for s in range(8)] + [wall_span("deep_utrap", s)
                                                          for s in range(8)]
    assert min(depths) < 4.0 and max(depths) > 12.0 and max(depths) < 15.0 + 1.2


def test_hetero_robots_differ_in_size_speed_and_braking():
    s = parse_scenario(generate("hetero", seed=3))
    assert np.ptp(s.radii) > 0.2 and np.ptp(s.limits.v_max) > 0.1
    assert len(set(np.round(s.limits.a_max / s.limits.v_max, 3))) == len(s.robots)


def test_room_goals_lie_near_the_walls_with_small_robots():
    for seed in SEEDS:
        s = parse_scenario(generate("room", seed=seed))
        assert np.all(s.radii <= 0.35)
        clear = obstacle_clearance_matrix(s.goals, s.radii, s.obstacles).min(axis=1)
        assert np.all(clear <= 2.0 * s.radii + 0.06), (seed, clear)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_the_paper_cases_are_rows_seed_0_is_the_file(case):
    from apf_multi.core.scenario import load_scenario

    file = load_scenario(REPO / "config" / f"{case}.yaml")
    s0 = parse_scenario(generate(case, seed=0, strategy="paper"))
    assert s0.gains == file.gains and np.array_equal(s0.starts, file.starts)
    assert np.array_equal(s0.goals, file.goals) and s0.duration == file.duration
    s1 = parse_scenario(generate(case, seed=1))
    moved = np.abs(s1.starts - file.starts)
    assert 0 < moved[:, :2].max() <= 2.0 and moved[:, 2].max() <= 0.2 + 1e-9
    with pytest.raises(FamilyError, match="n must be"):
        generate(case, n=3)


def test_ungoverned_labels_switch_the_governor_off():
    d = generate("door", seed=0, strategy="paper-ungoverned")
    assert d["supervisor"]["strategy"] == "paper" and d["supervisor"]["governor"] is False
    assert not parse_scenario(d).supervisor.governor
    assert parse_scenario(generate("door", seed=0, strategy="paper")).supervisor.governor
    with pytest.raises(FamilyError, match="unknown strategy"):
        generate("door", strategy="teleport-ungoverned")


@pytest.mark.parametrize("family", [f for f in GENERATED if f != "room"])
def test_goals_are_reachable_by_construction(family):
    """Goals keep twice the default influence distance (plus discs and a radius) apart and
    (but in a corridor) one influence distance plus a radius from obstacles, so failures
    are the field's, not the generator's."""
    from apf_multi.core.scale import RobotScale

    for seed in SEEDS:
        n = 4 if family not in ("utrap", "deep_utrap") else 3
        s = parse_scenario(generate(family, n=n, seed=seed))
        reach = np.array([RobotScale(r.radius, r.v_max, r.a_max, r.w_max).influence
                          for r in s.robots])
        g = s.goals
        gap = np.linalg.norm(g[:, None] - g[None], axis=2) - s.radii[:, None] - s.radii[None]
        np.fill_diagonal(gap, np.inf)
        assert gap.min() >= 2.0 * reach.min() - 1e-2, (family, seed)
        if s.obstacles.count and family != "corridor":
            clear = obstacle_clearance_matrix(g, s.radii, s.obstacles)
            assert (clear.min(axis=1) >= reach - 1e-2).all(), (family, seed)
        starts = s.starts[:, :2]
        sep = (np.linalg.norm(starts[:, None] - starts[None], axis=2)
               - s.radii[:, None] - s.radii[None])
        np.fill_diagonal(sep, np.inf)
        assert sep.min() > 0.0, (family, seed)


@pytest.mark.parametrize("family", GENERATED)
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


@pytest.mark.parametrize("family", GENERATED)
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_n_is_respected(family, n):
    if family in ("corridor", "antipodal", "crossing") and n < 2:
        with pytest.raises(FamilyError, match="n must be"):
            generate(family, n=n)
        return
    s = parse_scenario(generate(family, n=n, seed=1))
    assert len(s.robots) == n
    assert s.names == [f"robot{i + 1}" for i in range(n)]
    assert [r.master for r in s.robots] == [True] + [False] * (n - 1)


def test_strategy_and_parameters_go_into_the_file():
    d = generate("corridor", seed=2, strategy="none", width=(5.0, 5.0))
    s = parse_scenario(d)
    assert s.supervisor.strategy == "none" and not s.supervisor.enabled
    walls = s.obstacles.polygons()  # one each side: inner faces at y = +-width / 2
    assert sorted(np.sign(p[:, 1].mean()) for p in walls) == [-1.0, 1.0]
    width = 2 * min(np.abs(p[:, 1]).min() for p in walls)
    assert width == pytest.approx(5.0 * s.radii[0], abs=4e-3)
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
    """The families are hard for the plain APF (and it never collides there)."""
    outcomes = [_outcome(family, seed) for seed in range(6)]
    failures = sum(not ok for ok, _ in outcomes)
    assert failures >= 3, f"{family}: plain APF failed only {failures}/6"
    assert all(s["collisions"] == 0 for _, s in outcomes)


def test_one_robot_alone_is_stopped_by_the_door_and_vortex_follow_passes_it():
    """Doors 3-5 radii wide are narrower than twice the default influence distance: the
    plain field stops even a lone robot in front of it (Koren and Borenstein's closely
    spaced obstacles), and vortex_follow's way-is-clear leave takes it through."""
    alone = [_outcome("door", seed, n=1)[0] for seed in range(4)]
    assert not any(alone)
    for seed in range(4):
        s = parse_scenario(generate("door", n=1, seed=seed, strategy="vortex_follow"))
        m = run(s, stop_on_deadlock=10.0).summary()
        assert all(r.reached for r in m.robots.values()) and m.collisions == 0, seed
