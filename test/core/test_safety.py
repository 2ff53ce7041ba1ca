"""The boost look-ahead and the cornered check of a batch of runs (dense over each run's
obstacles, pruning as a mask) answer as the pruned per-run pass (obstacle_pairs) does,
run by run, and the one-run functions are those of a batch of one."""

from __future__ import annotations

import numpy as np
import pytest

from apf_multi.core.geometry import Obstacles, ObstacleStack, box_polygon, obstacle_pairs
from apf_multi.core.strategies import safety

SAFETY, HORIZON, V_MIN, D_MIN = 0.5, 1.0, 0.3, 2.0


def _pruned_unsafe(m, v, pose, distance, radii, obstacles):
    """The look-ahead as written before batches: obstacle_pairs over five probes."""
    if distance[m] < D_MIN or v[m] >= V_MIN:
        return False
    travel = (v[m] + V_MIN) * HORIZON
    ahead = pose[m, :2] + travel * np.array([np.cos(pose[m, 2]), np.sin(pose[m, 2])])
    probe = np.linspace(0.0, 1.0, 5)[:, None] * (ahead - pose[m, :2]) + pose[m, :2]
    if len(obstacle_pairs(probe, np.full(5, radii[m]), obstacles, SAFETY).robot):
        return True
    others = np.delete(np.arange(len(pose)), m)
    gaps = (np.linalg.norm(probe[:, None, :] - pose[None, others, :2], axis=2)
            - radii[m] - radii[others][None, :])
    return bool(np.any(gaps < SAFETY))


def _pruned_cornered(m, v, pose, radii, a_max, obstacles):
    speed = float(v[m]) + V_MIN
    reach = SAFETY + speed * speed / (2.0 * float(a_max[m]))
    here = pose[m : m + 1, :2]
    if len(obstacle_pairs(here, radii[m : m + 1], obstacles, reach).robot):
        return True
    others = np.delete(np.arange(len(pose)), m)
    gaps = np.linalg.norm(pose[others, :2] - here, axis=1) - radii[m] - radii[others]
    return bool(np.any(gaps < reach))


def _runs(count: int, seed: int):
    """Runs of three robots among two circles and two boxes (equal shapes: one stack)."""
    rng = np.random.default_rng(seed)
    scenes = [Obstacles.build(
        circles=[(tuple(rng.uniform(0, 6, 2)), rng.uniform(0.2, 1.0)) for _ in range(2)],
        polygons=[box_polygon(tuple(rng.uniform(0, 6, 2)), tuple(rng.uniform(0.3, 2.0, 2)),
                              rng.uniform(-np.pi, np.pi)) for _ in range(2)])
        for _ in range(count)]
    pose = np.concatenate([rng.uniform(0, 6, (count, 3, 2)),
                           rng.uniform(-np.pi, np.pi, (count, 3, 1))], axis=-1)
    v = rng.uniform(-0.1, 0.5, (count, 3))
    distance = rng.uniform(0.0, 8.0, (count, 3))
    radii = rng.uniform(0.1, 0.5, (count, 3))
    a_max = rng.uniform(0.3, 2.0, (count, 3))
    m = rng.integers(0, 3, count)
    return scenes, pose, v, distance, radii, a_max, m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_checks_answer_as_the_pruned_pass_run_by_run(seed: int) -> None:
    scenes, pose, v, distance, radii, a_max, m = _runs(300, seed)
    stack = ObstacleStack.of(scenes)
    unsafe = safety.boost_unsafe_runs(m, v, pose, distance, radii, stack, v_min=V_MIN,
                                      d_min=D_MIN, safety_distance=SAFETY, horizon=HORIZON,
                                      rule_done=np.zeros(len(m), dtype=bool))
    cornered = safety.cornered_runs(m, v, pose, radii, a_max, stack, v_min=V_MIN,
                                    safety_distance=SAFETY)
    for j, obstacles in enumerate(scenes):
        args = (int(m[j]), v[j], pose[j])
        expect_unsafe = _pruned_unsafe(*args, distance[j], radii[j], obstacles)
        expect_cornered = _pruned_cornered(*args, radii[j], a_max[j], obstacles)
        assert unsafe[j] == expect_unsafe, f"run {j}: unsafe"
        assert cornered[j] == expect_cornered, f"run {j}: cornered"
        assert safety.boost_unsafe(*args, distance[j], radii[j], obstacles, v_min=V_MIN,
                                   d_min=D_MIN, safety_distance=SAFETY, horizon=HORIZON,
                                   rule_done=False) == expect_unsafe, f"run {j}: alone"
        assert safety.cornered(*args, radii[j], a_max[j], obstacles, v_min=V_MIN,
                               safety_distance=SAFETY) == expect_cornered, f"run {j}: alone"
    for answers in (unsafe, cornered):  # the sample has both answers
        assert 0.1 < answers.mean() < 0.9, answers.mean()


def test_a_run_whose_rule_is_done_is_never_unsafe() -> None:
    scenes, pose, v, distance, radii, _, m = _runs(50, 3)
    done = np.arange(len(m)) % 2 == 0
    unsafe = safety.boost_unsafe_runs(m, v, pose, distance, radii, ObstacleStack.of(scenes),
                                      v_min=V_MIN, d_min=D_MIN, safety_distance=SAFETY,
                                      horizon=HORIZON, rule_done=done)
    assert not unsafe[done].any() and unsafe[~done].any()
