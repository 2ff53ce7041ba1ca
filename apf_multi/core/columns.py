"""Per-run parameters of a batch of runs as ``(B, 1)`` columns: the loop's elementwise
arithmetic with them broadcasts over a batch's ``(B, N)`` arrays and gives each run the
numbers its own scalars give it (the same IEEE operations)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any, TypeVar

import numpy as np

from apf_multi.core.control import ControlGains
from apf_multi.core.supervisor import StuckParams
from apf_multi.core.types import BoolArray, IntArray

_Params = TypeVar("_Params", ControlGains, StuckParams)


def per_run(items: Sequence[_Params]) -> _Params:
    """Per-run parameters (``ControlGains`` or ``StuckParams`` of each run) as one of the
    same type whose fields are ``(B, 1)`` arrays: the loop's elementwise arithmetic with
    them broadcasts over a batch's ``(B, N)`` arrays and gives each run the numbers its
    own scalars give it (the same IEEE operations)."""
    kind = type(items[0])
    columns: list[Any] = [np.array([[getattr(x, f.name)] for x in items], dtype=float)
                          for f in fields(kind)]
    return kind(*columns)


def take_rows(params: _Params, keep: BoolArray | IntArray) -> _Params:
    """The columns of runs ``keep`` only."""
    return type(params)(*(getattr(params, f.name)[keep] for f in fields(params)))
