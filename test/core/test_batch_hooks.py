"""A strategy's batch hooks (Strategy.prepare_runs, Strategy.steer_runs: what the batched
runner calls) give every run what its own per-run hooks give, to the bit, and leave the
same state behind: random states over many steps, runs of a family's seeds (their own
scales and parameters), some without a master. A subclass that replaces a hook is not
served by its parent's batch form."""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable

import numpy as np
import pytest

from apf_multi.core import strategies
from apf_multi.core.families import generate
from apf_multi.core.fleet import FleetController, prepare_runs, steer_runs
from apf_multi.core.geometry import ObstacleStack
from apf_multi.core.scenario import parse_scenario
from apf_multi.core.strategies import paper_safe, vortex_follow
from apf_multi.core.strategies.base import Strategy
from apf_multi.core.strategies.paper import Paper
from apf_multi.core.strategies.random_kicks import RandomKicks
from apf_multi.core.strategies.vortex_follow import VortexFollow

RUNS, STEPS = 6, 150
STATE = ("leave_at", "side", "leg", "leg_length", "parked", "closest", "pass_left", "way",
         "last_xy", "turns", "follows", "kick", "kick_until", "done")


def _controllers(strategy: str, family: str, masterless: bool = False
                 ) -> list[FleetController]:
    out = []
    for seed in range(RUNS):
        data = generate(family, seed=seed, strategy=strategy)
        if masterless and seed % 3 == 2:  # some runs without a master
            for robot in data["robots"]:
                robot.pop("master", None)
        out.append(FleetController.for_scenario(parse_scenario(data)))
    return out


def _counting(func: Callable[..., np.ndarray], name: str, flagged: dict[str, int]
              ) -> Callable[..., np.ndarray]:
    def counted(*args: object, **kwargs: object) -> np.ndarray:
        out = func(*args, **kwargs)
        flagged[name] += int(np.count_nonzero(out))
        return out
    return counted


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(
            np.ascontiguousarray(a).view(np.uint8), np.ascontiguousarray(b).view(np.uint8))
    return bool(a == b)


def _state(s: Strategy) -> list[object]:
    out: list[object] = [getattr(s, k) for k in STATE if hasattr(s, k)]
    for part in ("stuck", "boost", "progress", "leg_progress"):
        x = getattr(s, part, None)
        if x is not None:  # (not the private: a batch form's caches, not a run's state)
            public = [v for k, v in vars(x).items() if not k.startswith("_")]
            out += [v for v in public if isinstance(v, np.ndarray | bool | int)]
            out += [v for d in public if hasattr(d, "__dict__")
                    for v in vars(d).values() if isinstance(v, np.ndarray | bool | int)]
    if hasattr(s, "virtual"):
        out.append(len(s.virtual))
    return out


CASES = [(strategy, family, False) for strategy in strategies.names()
         for family in ("door", "antipodal")] + [
    (strategy, "door", True) for strategy in strategies.names()
    if not strategies.get(strategy).needs_master] + [
    ("vortex_follow", "hetero", False)]  # robots of other radii: followers and drives
# through openings of several sizes in one run (VortexFollow's batched pulls)


@pytest.mark.parametrize("strategy,family,masterless", CASES)
def test_batch_hooks_equal_each_runs_hooks(strategy: str, family: str, masterless: bool,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    flagged = {"boost_unsafe_runs": 0, "cornered_runs": 0}  # runs the batched checks flag
    for module in (paper_safe, vortex_follow):
        for name in flagged:
            if hasattr(module, name):
                monkeypatch.setattr(module, name, _counting(getattr(module, name), name,
                                                            flagged))
    rng = np.random.default_rng(len(strategy) * 7 + len(family))
    batched = _controllers(strategy, family, masterless)
    alone = copy.deepcopy(batched)
    n = batched[0].fleet.n
    goals = np.stack([c.fleet.goals for c in batched])
    radii = np.stack([c.fleet.radii for c in batched])
    t = rng.uniform(0.0, 3.0, RUNS)
    events = 0
    for step in range(STEPS):
        pose = np.concatenate([goals + rng.normal(0.0, 3.0, (RUNS, n, 2)),
                               rng.uniform(-4.0, 4.0, (RUNS, n, 1))], axis=-1)
        # stalled for a while (stuck, following, kicks), then moving again
        slow = rng.random((RUNS, n)) < (0.95 if step % 60 < 30 else 0.05)
        speed = np.where(slow, rng.uniform(-0.01, 0.01, (RUNS, n)), rng.uniform(0, 1, (RUNS, n)))
        distance = np.where(rng.random((RUNS, n)) < 0.97, rng.uniform(2.5, 9.0, (RUNS, n)),
                            rng.uniform(0.0, 2.5, (RUNS, n)))
        active = rng.random((RUNS, n)) < 0.9
        v = rng.uniform(-0.2, 1.0, (RUNS, n))
        v[rng.random((RUNS, n)) < 0.02] = np.nan  # a planner's bad number: no boost counted
        speed[rng.random((RUNS, n)) < 0.002] = np.nan
        w = rng.uniform(-1.0, 1.0, (RUNS, n))
        preps_b = prepare_runs(batched, t, pose, speed, distance)
        preps_a = [c.prepare(float(t[j]), pose[j], speed[j], distance[j])
                   for j, c in enumerate(alone)]
        for j, ((oa, ga, ea), (ob, gb, eb)) in enumerate(zip(preps_a, preps_b, strict=True)):
            assert oa.count == ob.count and all(
                _same(x, y) for x, y in zip(oa.broadcast, ob.broadcast, strict=True)), j
            assert ga == gb, j
            assert (ea is None) == (eb is None) and (ea is None or _same(ea, eb)), j
        stack = ObstacleStack.of([p[0] for p in preps_b]) if len(
            {p[0].capsules.start.shape for p in preps_b}) == 1 else None
        if stack is not None and all(c.strategy.command_is_rules_then_governor
                                     for c in batched):
            vb, wb = v.copy(), w.copy()
            boosted_b = steer_runs(batched, vb, wb, pose, distance, active, radii, stack)
            for j, c in enumerate(alone):
                va, wa = v[j].copy(), w[j].copy()
                boosted_a = c.strategy.steer(va, wa, pose[j], distance[j], active[j])
                c.boosts += int(np.count_nonzero(boosted_a))
                assert _same(va, vb[j]) and _same(wa, wb[j]), j
                assert bool(boosted_a.any()) == bool(boosted_b[j]), j
                events += int(boosted_a.any())
        for j, (a, b) in enumerate(zip(alone, batched, strict=True)):
            assert a.boosts == b.boosts, j
            sa, sb = _state(a.strategy), _state(b.strategy)
            assert len(sa) == len(sb) and all(_same(x, y) for x, y in zip(sa, sb, strict=True)), j
        t = t + rng.uniform(0.02, 0.06, RUNS)
    if family == "hetero":  # a case for the followers' pulls, not for boosts
        return
    if strategy in ("paper", "paper_safe", "vmin_all", "vortex_follow"):
        assert events > 0, "the case must boost"
    if strategy in ("paper_safe", "vortex_follow") and not masterless:
        assert flagged["boost_unsafe_runs"] > 0, "the case must have unsafe boosts"
    if strategy == "vortex_follow" and not masterless:
        assert flagged["cornered_runs"] > 0, "the case must have cornered masters"


class CappedPaper(Paper):
    """A subclass with rules of its own."""

    def steer(self, v, w, pose, distance, active):  # type: ignore[no-untyped-def]
        np.minimum(v, 0.05, out=v)
        return np.zeros(len(v), dtype=bool)


def test_a_subclass_with_its_own_rules_is_not_served_by_the_parents_batch_form() -> None:
    runs = [CappedPaper(c.fleet, c.strategy.params) for c in _controllers("paper", "door")]
    v = np.full((RUNS, 2), 1.0)
    pose = np.zeros((RUNS, 2, 3))
    distance = np.full((RUNS, 2), 10.0)
    active = np.ones((RUNS, 2), dtype=bool)
    CappedPaper.steer_batch(runs, v, v.copy(), pose, distance, active, np.ones((RUNS, 2)),
                            ObstacleStack.of([r.obstacles for r in runs]))
    assert np.all(v == 0.05)


def test_a_class_that_writes_a_batch_form_must_name_the_hooks_it_stands_for() -> None:
    with pytest.raises(TypeError, match="steer_runs_stands_for"):
        class Unnamed(Paper):
            @classmethod
            def steer_runs(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
                return super().steer_runs(*args, **kwargs)

    class Named(Paper):
        steer_runs_stands_for = ()

        @classmethod
        def steer_runs(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
            return super().steer_runs(*args, **kwargs)

    assert Named.batch_form_holds("steer_runs")
    assert not CappedPaper.batch_form_holds("steer_runs")

    class CappedWithItsOwnForm(CappedPaper):  # a form of its own, calling Paper's
        steer_runs_stands_for = ()

        @classmethod
        def steer_runs(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
            return super().steer_runs(*args, **kwargs)

    assert not CappedWithItsOwnForm.batch_form_holds("steer_runs")


class ParkedFollow(VortexFollow):
    """A subclass whose parked robots count as not following."""

    @property
    def following(self):  # type: ignore[no-untyped-def]
        return np.isfinite(self.leave_at) & ~self.parked


def test_a_vortex_follow_subclass_with_its_own_following_is_prepared_run_by_run() -> None:
    assert VortexFollow.batch_form_holds("prepare_runs")
    assert not ParkedFollow.batch_form_holds("prepare_runs")
    assert Paper.batch_form_holds("steer_runs") and Paper.batch_form_holds("prepare_runs")


class SteadyKicks(RandomKicks):
    """A subclass with an extra force of its own."""

    def extra_force(self, t, distance, k_att):  # type: ignore[no-untyped-def]
        return np.full(len(distance), 0.5 + 0j)


def test_a_subclass_with_its_own_force_is_not_served_by_the_parents_batch_prepare() -> None:
    runs = [SteadyKicks(c.fleet, c.strategy.params) for c in _controllers("random", "door")]
    preps = SteadyKicks.prepare_batch(runs, np.zeros(RUNS), np.zeros((RUNS, 2, 3)),
                                      np.zeros((RUNS, 2)), np.full((RUNS, 2), 10.0))
    assert all(extra is not None and np.all(extra == 0.5) for _, _, extra in preps)


def test_a_class_without_prepare_hooks_of_its_own_is_prepared_once() -> None:
    """A strategy with no preparation hook of its own (``none``, ``paper`` and its
    speed-rule kin) gives the batched runner a fixed preparation, what its ``prepare``
    gives at every step; one with a hook, or a batch ``prepare_runs`` (a classmethod) of
    its own, gives none. Broken once (hooks compared as read off the class, where a
    classmethod is a new object at every read: no class was ever fixed): fails."""
    from apf_multi.core.fleet import FleetController

    fixed = {}
    for strategy in strategies.names():
        c = _controllers(strategy, "door")[0]
        fixed[strategy] = c.strategy.fixed_preparation
        if fixed[strategy] is not None:
            n = c.fleet.n
            prep = c.strategy.prepare(0.0, np.zeros((n, 3)), np.zeros(n), np.full(n, 10.0))
            assert prep[0] is fixed[strategy][0] and prep[1] is fixed[strategy][1]
            assert prep[2] is None and fixed[strategy][2] is None
    assert {s for s, f in fixed.items() if f is not None} == {
        "none", "paper", "paper_safe", "vmin_all"}, fixed

    class OwnBatch(Paper):
        prepare_runs_stands_for = ()

        @classmethod
        def prepare_runs(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
            return super().prepare_runs(*args, **kwargs)

    class OwnHook(Paper):
        def before_plan(self, t, pose, speed, distance):  # type: ignore[no-untyped-def]
            pass

    class OwnEach(Paper):
        @classmethod
        def prepare_each(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
            return super().prepare_each(*args, **kwargs)

    base = _controllers("paper", "door")[0]
    assert isinstance(base, FleetController)
    for cls in (OwnBatch, OwnHook, OwnEach):
        assert cls(base.fleet, base.strategy.params).fixed_preparation is None, cls


def test_vortex_follow_pulls_of_a_batch_equal_each_runs(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """VortexFollow.prepare_runs measures the followers' pulls and the drives through
    openings of runs whose obstacles stack in one pass (_pulls_together), and probes their
    followers' ways for openings in one (_openings_together): each run's extra force and
    state equal its own prepare's, to the bit, with followers near walls (ways along or
    against them; some find openings, some not) and several robots of other radii driving
    through openings in one run (hetero: seeds of two obstacle shapes, so runs stacked and
    alone)."""
    seen = {"runs": 0, "followers": 0, "mixed_drives": 0, "probed_runs": 0, "openings": 0}
    together = vortex_follow._pulls_together

    def spy(runs, s, at, *args):  # type: ignore[no-untyped-def]
        seen["runs"] += len(runs)
        seen["followers"] += int(np.count_nonzero(s.following[at]))
        drives = s.pass_left[at] > 0.0
        radii = np.stack([r.fleet.radii for r in runs])
        seen["mixed_drives"] += sum(len(set(radii[k][drives[k]].tolist())) > 1
                                    for k in range(len(runs)))
        return together(runs, s, at, *args)

    openings = vortex_follow._openings_together

    def probing(runs, s, at, obstacles, pose, distance, done):  # type: ignore[no-untyped-def]
        before = int(np.count_nonzero(done[at]))
        searched = openings(runs, s, at, obstacles, pose, distance, done)
        seen["probed_runs"] += len(runs) if searched else 0
        seen["openings"] += int(np.count_nonzero(done[at])) - before
        return searched

    monkeypatch.setattr(vortex_follow, "_pulls_together", spy)
    monkeypatch.setattr(vortex_follow, "_openings_together", probing)
    rng = np.random.default_rng(11)
    batched = _controllers("vortex_follow", "hetero")
    alone = copy.deepcopy(batched)
    n = batched[0].fleet.n
    goals = np.stack([c.fleet.goals for c in batched])
    caps = [c.fleet.obstacles.capsules for c in batched]
    t = np.zeros(RUNS)
    for step in range(40):
        # each robot near one of its run's obstacles, within the influence distance
        xy = np.empty((RUNS, n, 2))
        for j, cap in enumerate(caps):
            o = rng.integers(0, len(cap.bound), n)
            angle = rng.uniform(0.0, 2.0 * np.pi, n)
            reach = cap.bound[o] + batched[j].fleet.radii + rng.uniform(-0.5, 4.0, n)
            xy[j] = cap.centroid[o] + reach[:, None] * np.stack([np.cos(angle),
                                                                 np.sin(angle)], axis=1)
        pose = np.concatenate([xy, rng.uniform(-4.0, 4.0, (RUNS, n, 1))], axis=-1)
        distance = np.linalg.norm(xy - goals, axis=-1)
        speed = rng.uniform(0.0, 0.01, (RUNS, n))
        if step:  # the same state in both: followers, their sides and ways, drives
            follow = rng.random((RUNS, n)) < 0.5
            # (not done, but some with an opening in reach: leave_at within the probe)
            leave = np.where(follow, distance - rng.uniform(0.0, 4.0, (RUNS, n)), np.inf)
            side = np.where(rng.random((RUNS, n)) < 0.5, 1.0, -1.0)
            way = np.where(rng.random((RUNS, n)) < 0.8,
                           np.exp(1j * rng.uniform(0.0, 2.0 * np.pi, (RUNS, n))), 0.0)
            drive = np.where(rng.random((RUNS, n)) < 0.5, rng.uniform(5.0, 9.0, (RUNS, n)),
                             0.0)
            for group in (batched, alone):
                for j, c in enumerate(group):
                    s = c.strategy
                    s.leave_at[:], s.side[:], s.way[:] = leave[j], side[j], way[j]
                    s.pass_left[:] = drive[j]
        preps_b = prepare_runs(batched, t, pose, speed, distance)
        preps_a = [c.prepare(float(t[j]), pose[j], speed[j], distance[j])
                   for j, c in enumerate(alone)]
        for j, ((_, _, ea), (_, _, eb)) in enumerate(zip(preps_a, preps_b, strict=True)):
            assert ea is not None and eb is not None and _same(ea, eb), (step, j)
            sa, sb = _state(alone[j].strategy), _state(batched[j].strategy)
            assert all(_same(x, y) for x, y in zip(sa, sb, strict=True)), (step, j)
        t = t + 0.05
    assert seen["followers"] > 60 and seen["mixed_drives"] > 10, seen
    assert seen["probed_runs"] > 50 and seen["openings"] > 20, seen
    assert seen["runs"] < 40 * RUNS  # some runs' obstacles do not stack: alone


def test_stuck_detection_over_runs_keeps_each_runs_state_and_follows_a_run_updated_alone(
        ) -> None:
    """NewlyStuck.update_runs (random's and virtual_obstacle's batch form) keeps one
    detector over the runs, each run's state a row of it: every step it gives what each
    run's own update gives, and a run updated alone in between (its state replaced) or a
    run leaving is followed, and so are copies (deepcopy, pickle) of the runs. Broken
    once (the kept detector reused while the runs have the same length, without checking
    their state): fails; once more (the kept detector copied with the runs): fails."""
    from apf_multi.core.strategies.base import NewlyStuck

    rng = np.random.default_rng(5)
    fleets = [c.fleet for c in _controllers("random", "door")]
    together = [NewlyStuck(f, 2.0) for f in fleets]
    alone = [NewlyStuck(f, 2.0) for f in fleets]
    n, stuck = fleets[0].n, 0
    for k in range(STEPS):
        t = np.full(len(together), 0.5 * k) + np.arange(len(together)) * 0.01
        # mostly standing still, now and then a move that ends it; now and then arrived
        speed = np.where(rng.random((len(together), n)) < 0.97, 0.0, 10.0)
        distance = np.where(rng.random((len(together), n)) < 0.97, 5.0, 0.0)
        got = NewlyStuck.update_runs(together, t[:, None], speed, distance)
        want = np.stack([r.update(float(t[j]), speed[j], distance[j])
                         for j, r in enumerate(alone)])
        assert np.array_equal(got, want), k
        if k in (50, 110):  # copied (deepcopy, pickle): the copies' arrays are their own
            together = (copy.deepcopy(together) if k == 50
                        else pickle.loads(pickle.dumps(together)))
        if k in (60, 115):  # one run stepped alone (a lone run's hook, say)
            together[2].update(50.0, np.full(n, 10.0), np.full(n, 5.0))
            alone[2].update(50.0, np.full(n, 10.0), np.full(n, 5.0))
        if k == 100:  # a run leaves
            del together[0], alone[0]
        stuck += int(got.sum())
    assert stuck > 20  # robots became stuck, again and again


def test_vortex_follow_keeps_its_stacked_arrays_only_while_no_run_replaced_them() -> None:
    """vortex_follow's batch form keeps its runs' arrays stacked from step to step (each
    run's arrays rows of them); a run prepared alone in between (whose arrays its own
    bookkeeping replaces) is stacked afresh, and so are copies of the runs: every step
    equals each run's own hooks. Broken once (the stacked arrays kept while the runs are
    the same objects): fails; once more (the stacked arrays copied with the runs): fails."""
    rng = np.random.default_rng(11)
    batched = _controllers("vortex_follow", "door")
    alone = copy.deepcopy(batched)
    n = batched[0].fleet.n
    goals = np.stack([c.fleet.goals for c in batched])
    t = rng.uniform(0.0, 3.0, RUNS)
    for step in range(STEPS):
        pose = np.concatenate([goals + rng.normal(0.0, 3.0, (RUNS, n, 2)),
                               rng.uniform(-4.0, 4.0, (RUNS, n, 1))], axis=-1)
        slow = rng.random((RUNS, n)) < (0.95 if step % 60 < 30 else 0.05)
        speed = np.where(slow, 0.0, rng.uniform(0, 1, (RUNS, n)))
        distance = rng.uniform(2.5, 9.0, (RUNS, n))
        if step == 30:  # copied: the copies' arrays are their own, written in place
            batched = copy.deepcopy(batched)
            for side in (batched, alone):
                side[1].strategy.closest[:] = np.inf  # (as a new goal resets it)
                side[1].strategy.leg_progress.best[:] = np.inf
        if step in (40, 41, 90):  # run 2 stepped alone, on both sides
            for side in (batched, alone):
                side[2].prepare(float(t[2]), pose[2], speed[2], distance[2])
        else:
            preps_b = prepare_runs(batched, t, pose, speed, distance)
            preps_a = [c.prepare(float(t[j]), pose[j], speed[j], distance[j])
                       for j, c in enumerate(alone)]
            for j, (pa, pb) in enumerate(zip(preps_a, preps_b, strict=True)):
                assert (pa[2] is None) == (pb[2] is None) and (pa[2] is None
                                                              or _same(pa[2], pb[2])), (step, j)
        for j, (a, b) in enumerate(zip(alone, batched, strict=True)):
            sa, sb = _state(a.strategy), _state(b.strategy)
            assert all(_same(x, y) for x, y in zip(sa, sb, strict=True)), (step, j)
        t = t + rng.uniform(0.02, 0.06, RUNS)
    assert sum(c.strategy.follows for c in batched) > 0  # robots followed walls
