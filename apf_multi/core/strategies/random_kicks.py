"""``random``: a robot stuck for ``stuck.window`` gets a random extra force of
``perturbation_gain`` times its attraction, in a random direction, for
``perturbation_time`` seconds (the "random movement" escape cited by the paper, sec. III).
Randomness comes from ``supervisor.seed`` only."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from apf_multi.core.strategies.base import (
    PREPARE_HOOKS,
    Fleet,
    NewlyStuck,
    Preparation,
    Strategy,
    StrategyParams,
    knob,
)
from apf_multi.core.strategies.registry import register
from apf_multi.core.types import BoolArray, ComplexArray, FloatArray


@dataclass(frozen=True)
class RandomParams(StrategyParams):
    """Kicks for stuck robots."""

    d_min: float = knob(2.0, "the rule ends within this distance of the goal (m); also "
                             "where stuck detection stops counting")
    perturbation_gain: float = knob(1.0, "kick size relative to the attraction")
    perturbation_time: float = knob(2.0, "kick duration (s)")
    seed: int = knob(0, "seed of the kicks", kind="count")


class RandomKicks(Strategy[RandomParams]):
    """Random kicks, one per robot that becomes stuck."""

    params_type = RandomParams

    def __init__(self, fleet: Fleet, params: RandomParams) -> None:
        super().__init__(fleet, params)
        self.stuck = NewlyStuck(fleet, params.d_min)
        self.rng = np.random.default_rng(params.seed)
        self.kick = np.zeros(fleet.n, dtype=complex)
        self.kick_until = np.full(fleet.n, -np.inf)

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        new = self.stuck.update(t, speed, distance)
        if new.any():
            self._kick(t, new)

    def _kick(self, t: float, new: BoolArray) -> None:
        """A kick in a random direction for each robot ``new`` (just stuck)."""
        angle = self.rng.uniform(-np.pi, np.pi, int(new.sum()))
        self.kick[new] = np.exp(1j * angle)
        self.kick_until[new] = t + self.params.perturbation_time

    prepare_runs_stands_for = (*PREPARE_HOOKS, "_kick")

    @classmethod
    def prepare_runs(cls, runs: Sequence[Strategy[StrategyParams]], t: FloatArray,
                     pose: FloatArray, speed: FloatArray, distance: FloatArray
                     ) -> list[Preparation]:
        """The runs' stuck detection at once; kicks drawn and forces made per run, only
        where a robot became stuck or is being kicked."""
        mine = [cast(RandomKicks, r) for r in runs]
        times = t.tolist()
        new = NewlyStuck.update_runs([r.stuck for r in mine], t[:, None], speed, distance)
        for j in np.flatnonzero(new.any(axis=-1)).tolist():
            mine[j]._kick(times[j], new[j])
        kicking = cast(list[bool], (t[:, None] < np.stack([r.kick_until for r in mine])
                                    ).any(axis=-1).tolist())
        return [(r.obstacles, r.gains,
                 r.extra_force(times[j], distance[j], r.gains.k_att) if kicking[j] else None)
                for j, r in enumerate(mine)]

    def extra_force(self, t: float, distance: FloatArray, k_att: float) -> ComplexArray | None:
        kicking = t < self.kick_until
        if not kicking.any():
            return None
        force = kicking * (self.params.perturbation_gain * k_att) * distance * self.kick
        return cast(ComplexArray, force)


INFO = register("random", RandomKicks, runs_in="headless", boosts="nobody",
                summary="random kicks for stuck robots")
