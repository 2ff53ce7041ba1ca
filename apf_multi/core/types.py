"""Array types of the core: numpy arrays by element type (shapes are in the docstrings).

Every per-robot quantity is an array over robots (and, for a trace, over samples first),
never a list of per-robot objects: the core steps all robots at once.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
"""Real values, e.g. poses ``(N, 3)``, speeds ``(N,)``, a trace's poses ``(T, N, 3)``."""
IntArray: TypeAlias = NDArray[np.int64]
"""Indices and counts."""
BoolArray: TypeAlias = NDArray[np.bool_]
"""Masks, e.g. the robots still under way ``(N,)``."""
ComplexArray: TypeAlias = NDArray[np.complex128]
"""Planar vectors as ``x + iy``, e.g. forces ``(N,)`` (one complex product gives a dot and a
cross product at once)."""

Json: TypeAlias = "None | bool | int | float | str | list[Json] | dict[str, Json]"
"""A JSON value, as :func:`json.dumps` takes it (e.g. a run summary's ``to_dict()``)."""
