"""Obstacle geometry and neighbour search, vectorized over robots and obstacles.

Obstacles are circles and convex polygons. For every (robot, obstacle) pair we need the
clearance ``rho`` from the robot's disc to the obstacle's surface and the unit gradient of
that clearance (the direction that increases it), because the repulsive field is a function
of ``rho`` only. Robot-robot pairs use a uniform grid so that large fleets do not pay for
all N^2 pairs beyond the influence distance.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TypeAlias, TypeVar, cast

import numpy as np

from apf_multi.core.types import BoolArray, ComplexArray, FloatArray, IntArray

CapsuleArrays: TypeAlias = tuple[ComplexArray, ComplexArray, ComplexArray, FloatArray,
                                 FloatArray, FloatArray]
"""The arguments of :func:`surface_distance` after the points (see :class:`Capsules`)."""
_T = TypeVar("_T")

_EPS = 1e-12


@dataclass(frozen=True)
class Obstacles:
    """Static obstacles: ``M`` circles and ``P`` convex polygons (counter-clockwise vertices).

    Polygons are stored padded to the largest vertex count by repeating their last vertex,
    which adds zero-length edges that never win a minimum distance.
    """

    circle_centers: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    circle_radii: FloatArray = field(default_factory=lambda: np.zeros(0))
    polygon_vertices: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 2)))
    polygon_sizes: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @staticmethod
    def build(
        circles: list[tuple[tuple[float, float], float]] | None = None,
        polygons: list[FloatArray] | None = None,
    ) -> Obstacles:
        """Make obstacles from ``[((x, y), r), ...]`` and a list of ``(K, 2)`` vertex arrays."""
        circles = circles or []
        polygons = [ccw(np.asarray(p, dtype=float)) for p in (polygons or [])]
        centers = np.array([c for c, _ in circles], dtype=float).reshape(-1, 2)
        radii = np.array([r for _, r in circles], dtype=float)
        k_max = max((len(p) for p in polygons), default=3)
        padded = np.zeros((len(polygons), k_max, 2))
        for idx, poly in enumerate(polygons):
            padded[idx, : len(poly)] = poly
            padded[idx, len(poly) :] = poly[-1]
        sizes = np.array([len(p) for p in polygons], dtype=np.int64)
        return Obstacles(centers, radii, padded, sizes)

    @property
    def n_circles(self) -> int:
        return len(self.circle_radii)

    @property
    def n_polygons(self) -> int:
        return len(self.polygon_vertices)

    @property
    def count(self) -> int:
        return self._cached("_count", lambda: self.n_circles + self.n_polygons)

    def polygons(self) -> list[FloatArray]:
        """The polygons without padding, for drawing and messages."""
        return [self.polygon_vertices[i, : self.polygon_sizes[i]] for i in range(self.n_polygons)]

    def _cached(self, key: str, make: Callable[[], _T]) -> _T:
        value: _T | None = self.__dict__.get(key)
        if value is None:
            value = make()
            object.__setattr__(self, key, value)
        return value

    @property
    def capsules(self) -> Capsules:
        """All obstacles as padded capsules (computed once): see :class:`Capsules`."""
        return self._cached("_capsules", lambda: Capsules.of(self))

    @property
    def elements(self) -> int:
        """Work units of a dense pass per robot (obstacles x segments per obstacle)."""
        return self._cached("_elements", lambda: int(self.capsules.start.size))

    @property
    def broadcast(self) -> CapsuleArrays:
        """The capsule arrays of a dense pass, with a leading axis (see :class:`Capsules`)."""
        return self.capsules.broadcast

    @property
    def stack(self) -> ObstacleStack:
        """These obstacles as a stack of one run (computed once)."""
        return self._cached("_stack", lambda: ObstacleStack.of([self]))

    def stack_rows(self, width: int | None = None
                   ) -> tuple[CapsuleArrays, FloatArray, FloatArray]:
        """This run's part of an :class:`ObstacleStack`: its capsule arrays as
        :attr:`broadcast` has them, centroids and bounds; as they are (``width`` None), or
        in the ``width`` rows of a padded stack (:func:`padded_order`; computed once per
        width)."""
        caps = self.capsules
        if width is None:
            return caps.broadcast, caps.centroid, caps.bound

        def make() -> tuple[CapsuleArrays, FloatArray, FloatArray]:
            order = padded_order(self.count, width)
            phantom = order < 0
            far = PHANTOM_AT * (1.0 + 1.0j)
            rows = np.where(phantom, 0, order)
            arrays = []
            for array, fill in zip(caps.broadcast, (far, 0j, 0j, 0.0, -np.inf, 0.0),
                                   strict=True):
                row = array[0][rows]
                row[phantom] = fill
                arrays.append(row[None])  # the leading axis of a stack of one run
            centroid = caps.centroid[rows]
            centroid[phantom] = PHANTOM_AT
            bound = np.where(phantom, 0.0, caps.bound[rows])
            return cast(CapsuleArrays, tuple(arrays)), centroid, bound
        return self._cached(f"_padded{width}", make)


@dataclass(frozen=True)
class ObstacleStack:
    """The obstacles of several runs stacked for one dense pass over all of them (a batch):
    the capsule arrays of run ``b`` are row ``b`` of each array, ``(B, 1, O, K)`` (``O`` and
    ``K`` equal in every run: :func:`stack_key` groups runs that can share a pass), and
    their bounding circles, ``centroid`` ``(B, O, 2)`` and ``bound`` ``(B, O)``. A padded
    stack (:meth:`padded`, ``padded_to`` set) holds runs of different counts: a run's row
    ``o`` is not its obstacle ``o`` (:func:`padded_order`), and its spare rows are
    phantoms out of every reach, so what reads a stack by mask, minimum or sum is exact,
    what reads an obstacle's index is not."""

    count: int
    elements: int
    broadcast: CapsuleArrays
    centroid: FloatArray
    bound: FloatArray
    padded_to: int | None = None  # rows per run of a padded stack (:meth:`padded`)

    @staticmethod
    def of(runs: Sequence[Obstacles], width: int | None = None) -> ObstacleStack:
        """The runs' obstacles, of equal counts and capsule widths, as one stack; with
        ``width``, a padded stack (:meth:`padded`)."""
        parts = [o.stack_rows(width) for o in runs]
        count = runs[0].count if width is None else width
        arrays = zip(*(caps for caps, _, _ in parts), strict=True)
        return ObstacleStack(count, count * runs[0].capsules.start.shape[1],
                             cast(CapsuleArrays, tuple(np.stack(a) for a in arrays)),
                             np.stack([centroid for _, centroid, _ in parts]),
                             np.stack([bound for _, _, bound in parts]), width)

    @staticmethod
    def padded(runs: Sequence[Obstacles]) -> ObstacleStack:
        """The obstacles of runs with different counts (at most :data:`PADDED_COUNT`
        each, equal capsule widths) as one stack: each run's capsules in the order
        :func:`padded_order` gives, the rest of its rows phantoms (a point
        :data:`PHANTOM_AT` away, radius 0: beyond every reach, so no push and no pair).
        A dense pass sums each run's pushes, to the bit, as over its own obstacles, so
        runs whose counts differ (a strategy that adds obstacles) share one pass."""
        return ObstacleStack.of(runs, padded_width([o.count for o in runs]))

    def take(self, rows: Sequence[int] | IntArray) -> ObstacleStack:
        """The stack of runs ``rows`` only."""
        return ObstacleStack(self.count, self.elements,
                             cast(CapsuleArrays, tuple(a[rows] for a in self.broadcast)),
                             self.centroid[rows], self.bound[rows], self.padded_to)


def restack(runs: Sequence[Obstacles],
            kept: tuple[Sequence[Obstacles], ObstacleStack] | None = None) -> ObstacleStack:
    """The runs' obstacles as one stack: :meth:`ObstacleStack.of` when their counts are
    equal, else :meth:`ObstacleStack.padded`. ``kept``, the runs and stack of an earlier
    call (a batch planned again because some runs' obstacles changed): when it has as
    many runs and the same layout, its arrays are copied and only the changed runs' rows
    written, which costs far less than stacking every run again."""
    counts = {o.count for o in runs}
    width = None if len(counts) == 1 else padded_width(sorted(counts))
    if kept is not None:
        old_runs, old = kept
        changed = [j for j, (a, b) in enumerate(zip(old_runs, runs, strict=False))
                   if a is not b]
        if (len(old_runs) == len(runs) and old.padded_to == width
                and old.count == (width or runs[0].count)
                and old.broadcast[0].shape[-1] == runs[0].capsules.start.shape[1]
                and 2 * len(changed) <= len(runs)):
            if not changed:
                return old
            arrays = [a.copy() for a in old.broadcast]
            centroid, bound = old.centroid.copy(), old.bound.copy()
            for j in changed:
                caps, centroid[j], bound[j] = runs[j].stack_rows(width)
                for array, row in zip(arrays, caps, strict=True):
                    array[j] = row[0]
            return ObstacleStack(old.count, old.elements, cast(CapsuleArrays, tuple(arrays)),
                                 centroid, bound, width)
    return ObstacleStack.of(runs, width)


PADDED_COUNT = 63
"""The most obstacles a padded stack (:meth:`ObstacleStack.padded`) has per run: a dense
pass sums a robot's obstacle pushes over them with ``sum(axis=-1)``, whose pairwise
summation keeps ``2 x 63`` floats in one block (numpy sums blocks of up to 128 in four
complex lanes, then the last ``count % 4`` terms one by one)."""

PHANTOM_AT = 1e150
"""Where a padded stack's phantom capsules sit (x = y, m): beyond any influence distance,
braking reach or safety distance (a governor's reach with an ``a_max`` of 1e-10 m/s² is
still far short), and small enough that the squares the passes take of it (1e300) stay
finite."""


def padded_runs(obstacles: Obstacles, reach: float) -> bool:
    """Can these obstacles join a padded stack, for a run whose influence distance and
    reaches are at most ``reach`` (m)? Between 1 and :data:`PADDED_COUNT` of them, and
    the phantoms out of reach."""
    return 0 < obstacles.count <= PADDED_COUNT and reach < PHANTOM_AT / 10.0


def padded_width(counts: Sequence[int]) -> int:
    """Rows per run of a padded stack of runs with these obstacle counts: 3 more than the
    largest multiple of 4 among them, so every run's last ``count % 4`` obstacles fit in
    the three rows that numpy sums one by one (:func:`padded_order`)."""
    width = 4 * (max(counts) // 4) + 3
    if min(counts) < 1 or width > PADDED_COUNT:
        raise ValueError(f"a padded stack holds 1 to {PADDED_COUNT} obstacles a run, "
                         f"not {min(counts)}-{max(counts)}")
    return width


def padded_order(count: int, width: int) -> IntArray:
    """Which obstacle each of the ``width`` rows of a padded stack holds for a run of
    ``count`` (-1: a phantom). The run's first ``4 * (count // 4)`` obstacles keep their
    rows, so in numpy's pairwise sum each adds to the same lane in the same order; the
    phantoms' pushes are zeros (±0.0 parts), which leave a lane as it is (+0.0 turns a
    -0.0 lane into +0.0, but an add.reduce's sum starts at +0.0 anyway); the last
    ``count % 4`` go to the last three rows, which are summed one by one after the lanes,
    as they are without padding. (A robot at an infinite position gets NaN either way,
    though its sign bit may differ.)"""
    whole = 4 * (count // 4)
    tail = count - whole
    order = np.full(width, -1, dtype=np.int64)
    order[:whole] = np.arange(whole)
    order[width - 3:width - 3 + tail] = np.arange(whole, count)
    return order


def stack_key(obstacles: Obstacles) -> tuple[int, ...]:
    """Obstacles with equal keys stack into one :class:`ObstacleStack` (capsule shapes)."""
    return obstacles.capsules.start.shape


@lru_cache(maxsize=256)
def indices(n: int) -> IntArray:
    """``np.arange(n)``, made once per ``n`` (read only: shared by every caller)."""
    out = np.arange(n)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Capsules:
    """Every obstacle as ``K`` segments plus a radius, so one vectorized pass serves both
    kinds: a circle is ``K`` copies of its centre point with its radius, a convex polygon is
    its edges (padded with zero-length ones) with radius 0. Obstacle ``o`` is circle ``o`` for
    ``o < n_circles``, then polygon ``o - n_circles``. Points are complex numbers ``x + iy``:
    one complex product gives an edge's dot and cross product at once, which halves the
    number of numpy calls of a pass."""

    start: ComplexArray  # (O, K)
    vector: ComplexArray  # (O, K) edge vectors
    vector_conj: ComplexArray  # (O, K) complex conjugates of the edge vectors
    inv_length2: FloatArray  # (O, K); 0 for points and padding
    inside_pad: FloatArray  # (O, K): 0 on polygon edges, +inf on padding, -inf for circles
    radius: FloatArray  # (O,)
    centroid: FloatArray  # (O, 2) centre of a bounding circle
    bound: FloatArray  # (O,) radius of that bounding circle
    broadcast: CapsuleArrays  # the same arrays with a leading axis

    @staticmethod
    def of(obstacles: Obstacles) -> Capsules:
        m, p = obstacles.n_circles, obstacles.n_polygons
        k = obstacles.polygon_vertices.shape[1] if p else 1
        poly = obstacles.polygon_vertices.reshape(p, k, 2)
        start = np.concatenate([np.repeat(obstacles.circle_centers[:, None, :], k, axis=1),
                                poly.reshape(p, k, 2)])
        vector = np.concatenate([np.zeros((m, k, 2)), np.roll(poly, -1, axis=1) - poly])
        length2 = vector[..., 0] ** 2 + vector[..., 1] ** 2
        real = length2 > _EPS
        inv = np.where(real, 1.0 / np.where(real, length2, 1.0), 0.0)
        is_poly = np.arange(m + p) >= m
        counts = np.maximum(obstacles.polygon_sizes, 1)[:, None]
        weight = (np.arange(k)[None, :] < obstacles.polygon_sizes[:, None]) / counts
        poly_centroid = np.einsum("pk,pkd->pd", weight, poly) if p else np.zeros((0, 2))
        poly_bound = (np.linalg.norm(poly - poly_centroid[:, None, :], axis=2).max(axis=1)
                      if p else np.zeros(0))
        start_c = start[..., 0] + 1j * start[..., 1]
        vector_c = vector[..., 0] + 1j * vector[..., 1]
        # a point is inside a convex polygon when it lies left of every real edge: the
        # minimum over edges of (cross + pad) >= 0; the pads make padding edges never count
        # and circles never "inside" (their negative distance comes from the radius)
        pad = np.where(real, 0.0, np.inf)
        pad[~is_poly] = -np.inf
        radius = np.concatenate([obstacles.circle_radii, np.zeros(p)])
        arrays = (start_c, vector_c, np.conj(vector_c), inv, pad, radius)
        return Capsules(
            *arrays,
            np.concatenate([obstacles.circle_centers, poly_centroid]),
            np.concatenate([obstacles.circle_radii, poly_bound]),
            cast(CapsuleArrays, tuple(a[None] for a in arrays)),
        )

    def take(self, index: IntArray) -> CapsuleArrays:
        """The arrays of :func:`surface_distance` for obstacles ``index``."""
        return (self.start[index], self.vector[index], self.vector_conj[index],
                self.inv_length2[index], self.inside_pad[index], self.radius[index])


def as_complex(points: FloatArray) -> ComplexArray:
    """``(N, 2)`` real points as ``(N,)`` complex numbers ``x + iy`` (a view when possible)."""
    return np.ascontiguousarray(points, dtype=float).view(np.complex128)[..., 0]


def ccw(vertices: FloatArray) -> FloatArray:
    """Return the polygon's vertices in counter-clockwise order."""
    x, y = vertices[:, 0], vertices[:, 1]
    area2 = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return vertices if area2 >= 0 else vertices[::-1].copy()


def box_polygon(
    center: tuple[float, float], size: tuple[float, float], yaw: float = 0.0
) -> FloatArray:
    """Vertices of a ``size = (length, width)`` rectangle at ``center`` rotated by ``yaw``."""
    hx, hy = size[0] / 2.0, size[1] / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = np.cos(yaw), np.sin(yaw)
    out: FloatArray = local @ np.array([[c, s], [-s, c]]) + np.asarray(center, dtype=float)
    return out


@dataclass(frozen=True)
class ObstaclePairs:
    """Clearances for the (robot, obstacle) pairs that lie within the cut-off distance."""

    robot: IntArray  # (C,) robot index
    obstacle: IntArray  # (C,) obstacle index: circles first, then polygons
    clearance: FloatArray  # (C,) disc-to-surface distance, negative when overlapping
    normal: FloatArray  # (C, 2) unit gradient of the clearance w.r.t. the robot position


def obstacle_pairs(
    positions: FloatArray, radii: FloatArray, obstacles: Obstacles, cutoff: float, *,
    share: bool = False
) -> ObstaclePairs:
    """All (robot, obstacle) pairs with clearance at most ``cutoff``, in one vectorized pass.

    Bounding circles prune the pairs first, so only nearby obstacles are measured exactly.
    With ``share`` the search is kept for :func:`obstacle_pairs_within` at these positions
    (the field's search, which the braking governor's then reuses).
    """
    if obstacles.count == 0 or len(positions) == 0:
        return _NO_PAIRS
    inputs = (positions.copy(), radii.copy()) if share else None  # before: a thread may write
    caps = obstacles.capsules
    robot, obstacle = _near_pairs(positions, radii, caps, cutoff)
    if not len(robot):
        found = _NO_PAIRS
    else:
        surface, normal = surface_distance(as_complex(positions[robot])[:, None],
                                           *caps.take(obstacle))
        clearance = surface - radii[robot]
        keep = clearance <= cutoff
        found = _measured_pairs(robot[keep], obstacle[keep], clearance[keep], normal[keep])
    if inputs is not None:
        _share("obstacles", _Search(*inputs, cutoff, obstacles, found))
    return found


def obstacle_pairs_within(positions: FloatArray, radii: FloatArray, obstacles: Obstacles,
                          cutoff: float, rows: IntArray) -> ObstaclePairs:
    """The pairs :func:`obstacle_pairs` gives robots ``rows`` (``positions[rows]``) for
    ``cutoff``, in any order (for a caller that takes a minimum): the shared search's
    pairs when one was made at these positions with a cut-off at least ``cutoff``
    (filtered by the same two tests, bounding circle and clearance), else a search."""
    kept = _shared("obstacles", positions, radii, cutoff, obstacles)
    if isinstance(kept, DenseSurface):  # every pair measured: prune as the search would
        bound = _bound_clearance(positions[rows], radii[rows], obstacles.capsules)
        return DenseClearance(kept.clearance[rows], kept.normal[rows], bound).pairs(cutoff)
    if not isinstance(kept, ObstaclePairs):
        return obstacle_pairs(positions[rows], radii[rows], obstacles, cutoff)
    slot = np.full(len(positions), -1, dtype=np.int64)
    slot[rows] = np.arange(len(rows))
    caps = obstacles.capsules
    delta = positions[kept.robot] - caps.centroid[kept.obstacle]
    bound = (np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2) - caps.bound[kept.obstacle]
             - radii[kept.robot])
    keep = (slot[kept.robot] >= 0) & (bound <= cutoff) & (kept.clearance <= cutoff)
    return ObstaclePairs(slot[kept.robot[keep]], kept.obstacle[keep], kept.clearance[keep],
                         kept.normal[keep])


@dataclass(frozen=True)
class _Search:
    """A pair search kept for reuse: its inputs (copies) and what it found."""

    positions: FloatArray
    radii: FloatArray
    cutoff: float
    obstacles: Obstacles | ObstacleStack | None
    found: ObstaclePairs | RobotPairs | DenseSurface


SHARED_SEARCHES = 16
"""Shared searches kept at most (the latest ones, of both kinds): a large fleet's field
keeps two (its robot and its obstacle search), so a batch of up to 8 large fleets finds
each run's field searches when its governor asks (each run's field runs, then each run's
governor)."""

_SHARED: dict[tuple[str, bytes], _Search] = {}
"""The latest shared searches by kind ("obstacles", "robots") and the bytes of their
positions. An entry is added or replaced whole (under :data:`_SHARING`), and a reader
checks it against its own inputs, so threads that interleave get a valid answer or a
fresh search."""

_SHARING = threading.Lock()
"""Held while :data:`_SHARED` is written (an eviction walks the dict, which another
thread's insertion would change under it)."""


def _share(kind: str, search: _Search) -> None:
    """Keep ``search`` for :func:`_shared` (the oldest one goes beyond
    :data:`SHARED_SEARCHES`)."""
    key = (kind, search.positions.tobytes())
    with _SHARING:
        _SHARED.pop(key, None)
        _SHARED[key] = search
        while len(_SHARED) > SHARED_SEARCHES:
            del _SHARED[next(iter(_SHARED))]


def _shared(kind: str, positions: FloatArray, radii: FloatArray, cutoff: float,
            obstacles: Obstacles | ObstacleStack | None
            ) -> ObstaclePairs | RobotPairs | DenseSurface | None:
    """What a kept search of ``kind`` found, if it was made over these very inputs with
    a cut-off of at least ``cutoff`` (its pairs are then a superset), else None."""
    kept = _SHARED.get((kind, np.asarray(positions, dtype=float).tobytes()))
    if (kept is None or kept.obstacles is not obstacles or not cutoff <= kept.cutoff
            or not _same_bits(kept.positions, positions) or not _same_bits(kept.radii, radii)):
        return None
    return kept.found


def _same_bits(a: FloatArray, b: FloatArray) -> bool:
    """Equal float64 arrays to the bit (-0.0 is not 0.0, NaN is NaN)."""
    return (a.shape == b.shape and a.dtype == b.dtype == np.float64
            and bool(np.array_equal(a.view(np.int64), b.view(np.int64))))


def _measured_pairs(robot: IntArray, obstacle: IntArray, clearance: FloatArray, normal: ComplexArray
           ) -> ObstaclePairs:
    """:class:`ObstaclePairs` of measured pairs, the complex normals viewed as (x, y)."""
    return ObstaclePairs(robot, obstacle, clearance,
                         np.ascontiguousarray(normal).view(np.float64).reshape(-1, 2))


def _bound_clearance(positions: FloatArray, radii: FloatArray,
                     caps: Capsules | ObstacleStack) -> FloatArray:
    """``(N, O)`` clearance of each disc to each obstacle's bounding circle (what pairs
    are pruned with: never more than the true clearance); ``(B, N, O)`` for discs
    ``(B, N, 2)`` and a stack of ``B`` runs' obstacles."""
    delta = positions[..., :, None, :] - caps.centroid[..., None, :, :]
    return (np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2) - caps.bound[..., None, :]
            - radii[..., :, None])


@dataclass(frozen=True)
class DenseClearance:
    """Every (robot, obstacle) pair measured: ``clearance`` ``(N, O)`` (disc to surface,
    negative when overlapping), ``normal`` its unit gradient (complex), and ``bound`` the
    bounding-circle clearance :func:`obstacle_pairs` prunes with. One pass gives a
    strategy both the pairs within a cut-off and the field's obstacle push."""

    clearance: FloatArray
    normal: ComplexArray
    bound: FloatArray

    def pairs(self, cutoff: float) -> ObstaclePairs:
        """What :func:`obstacle_pairs` gives these robots for ``cutoff``, to the bit."""
        keep = (self.bound <= cutoff) & (self.clearance <= cutoff)
        robot, obstacle = np.nonzero(keep)
        return _measured_pairs(robot, obstacle, self.clearance[keep], self.normal[keep])

    def take(self, rows: IntArray | BoolArray) -> DenseClearance:
        """The pairs of robots ``rows``."""
        return DenseClearance(self.clearance[rows], self.normal[rows], self.bound[rows])


@dataclass(frozen=True)
class DenseSurface:
    """The field's dense obstacle pass, kept for :func:`obstacle_pairs_within`: every
    (robot, obstacle) ``clearance`` ``(N, O)`` and its unit ``normal`` (complex), which are
    the bits :func:`obstacle_pairs` measures for the pairs it keeps."""

    clearance: FloatArray
    normal: ComplexArray


def share_dense(points: ComplexArray, radii: FloatArray, obstacles: Obstacles | ObstacleStack,
                clearance: FloatArray, normal: ComplexArray) -> None:
    """Keep a dense pass over discs at the complex ``points`` ``(N,)`` (or ``(B, N)``
    with a stack of ``B`` runs' obstacles) for the braking governor at the same positions,
    which would measure its pairs again (:func:`obstacle_pairs_within`,
    :func:`shared_dense`). ``points`` and ``radii`` must be the very arrays the pass
    measured, ones the caller never writes: the field passes its own copies, taken before
    the pass, as :func:`obstacle_pairs` does (a thread may write the arrays it was given);
    they are kept as they are."""
    positions = np.ascontiguousarray(points).view(np.float64).reshape(*points.shape, 2)
    _share("obstacles", _Search(positions, radii, math.inf, obstacles,
                                DenseSurface(clearance, normal)))


def shared_dense(positions: FloatArray, radii: FloatArray, obstacles: ObstacleStack
                 ) -> DenseSurface | None:
    """The dense pass :func:`share_dense` kept over these very positions ``(B, N, 2)``,
    radii and stack of obstacles, or None (a batch's governor after its field)."""
    kept = _shared("obstacles", positions, radii, math.inf, obstacles)
    return kept if isinstance(kept, DenseSurface) else None


def dense_clearance(positions: FloatArray, radii: FloatArray,
                    obstacles: Obstacles | ObstacleStack) -> DenseClearance:
    """:class:`DenseClearance` of discs at ``positions`` ``(N, 2)``: the arithmetic of
    :func:`obstacle_pairs` (its bounding-circle pruning, its exact measure) and of the
    field's dense obstacle pass for every pair. Several runs at once: ``positions``
    ``(B, N, 2)``, ``radii`` ``(B, N)`` and their obstacles stacked (each run's numbers
    those of its own pass; arrays ``(B, N, O)``)."""
    caps = obstacles.capsules if isinstance(obstacles, Obstacles) else obstacles
    bound = _bound_clearance(positions, radii, caps)
    surface, normal = surface_distance(as_complex(positions)[..., None, None],
                                       *obstacles.broadcast)
    return DenseClearance(surface - radii[..., None], normal, bound)


_EMPTY_INDEX = np.zeros(0, dtype=np.int64)
_NO_PAIRS = ObstaclePairs(_EMPTY_INDEX, _EMPTY_INDEX, np.zeros(0), np.zeros((0, 2)))
for _array in (_NO_PAIRS.robot, _NO_PAIRS.clearance, _NO_PAIRS.normal):
    _array.flags.writeable = False

GRID_PAIRS = 4096
"""Above this many robot x obstacle pairs (and a finite cut-off), a grid over the bounding
circles finds the candidate pairs instead of measuring every one."""


def _near_pairs(positions: FloatArray, radii: FloatArray, caps: Capsules, cutoff: float
                ) -> tuple[IntArray, IntArray]:
    """The (robot, obstacle) pairs whose bounding circles come within ``cutoff``, in
    row-major order (robot, then obstacle: the order every sum over them runs in)."""
    n, o = len(positions), len(caps.bound)
    if n * o <= GRID_PAIRS or not np.isfinite(cutoff):
        robot, obstacle = np.nonzero(_bound_clearance(positions, radii, caps) <= cutoff)
        return robot, obstacle
    # a pair within the cut-off has its centres at most `reach` apart: adjacent cells
    reach = cutoff + float(caps.bound.max()) + float(radii.max())
    robot, obstacle = grid_cross_pairs(positions, caps.centroid, reach * (1.0 + 1e-9) + 1e-9)
    delta = positions[robot] - caps.centroid[obstacle]
    near = np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2) - caps.bound[obstacle] - radii[robot]
    keep = near <= cutoff
    robot, obstacle = robot[keep], obstacle[keep]
    order = np.argsort(robot * o + obstacle)
    return robot[order], obstacle[order]


@lru_cache(maxsize=256)
def _row_starts(rows: int, k: int) -> IntArray:
    """Flat index of the first element of each row of ``k`` (read only, shared)."""
    out = np.arange(rows) * k
    out.flags.writeable = False
    return out


def surface_distance(
    p: ComplexArray,
    start: ComplexArray,
    vector: ComplexArray,
    vector_conj: ComplexArray,
    inv_length2: FloatArray,
    inside_pad: FloatArray,
    radius: FloatArray,
) -> tuple[FloatArray, ComplexArray]:
    """Signed distance from complex points to obstacle surfaces, broadcasting.

    ``p`` is ``(..., 1)``, the capsule arrays ``(..., K)`` or ``(...)`` (see
    :class:`Capsules`). Returns the distance (negative inside a polygon) and its unit
    gradient as a complex number, both of shape ``(...)``.
    """
    rel = p - start
    prod = rel * vector_conj  # real part: rel . edge, imaginary part: edge x rel
    t = np.minimum(np.maximum(prod.real * inv_length2, 0.0), 1.0)
    diff = rel - t * vector
    dist = np.abs(diff)
    k = dist.shape[-1]
    if k == 1:
        best, d = diff[..., 0], dist[..., 0]
    else:
        nearest = dist.argmin(axis=-1)
        flat = nearest.reshape(-1) + _row_starts(nearest.size, k)
        best = diff.reshape(-1)[flat].reshape(nearest.shape)
        d = dist.reshape(-1)[flat].reshape(nearest.shape)
    sign = np.where((prod.imag + inside_pad).min(axis=-1) >= 0.0, -1.0, 1.0)
    return sign * d - radius, best * (sign / np.maximum(d, _EPS))


def obstacle_clearance_matrix(
    positions: FloatArray, radii: FloatArray, obstacles: Obstacles
) -> FloatArray:
    """Dense (N, O) clearance of every robot disc to every obstacle surface (for metrics)."""
    n = len(positions)
    out = np.full((n, obstacles.count), np.inf)
    pairs = obstacle_pairs(positions, radii, obstacles, np.inf)
    out[pairs.robot, pairs.obstacle] = pairs.clearance
    return out


@dataclass(frozen=True)
class RobotPairs:
    """Robot-robot pairs ``i < j`` within the cut-off, with their disc-to-disc gap."""

    i: IntArray
    j: IntArray
    gap: FloatArray  # |p_i - p_j| - r_i - r_j
    normal: FloatArray  # (C, 2) unit vector from j to i


DENSE_ROBOT_LIMIT = 64
"""Up to this many robots all pairs are checked directly; above it a grid prunes them."""


def robot_pairs(positions: FloatArray, radii: FloatArray, cutoff: float, *,
                share: bool = False) -> RobotPairs:
    """All robot pairs whose gap is at most ``cutoff``. With ``share`` a grid search (more
    than :data:`DENSE_ROBOT_LIMIT` robots) is kept for :func:`robot_pairs_within` at these
    positions (the field's search, which the braking governor's then reuses)."""
    n = len(positions)
    if n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return RobotPairs(empty, empty, np.zeros(0), np.zeros((0, 2)))
    reach = cutoff + 2.0 * float(radii.max())
    grid = n > DENSE_ROBOT_LIMIT and np.isfinite(reach)
    inputs = (positions.copy(), radii.copy()) if share and grid else None
    i, j = grid_candidate_pairs(positions, reach) if grid else np.triu_indices(n, k=1)
    delta = positions[i] - positions[j]
    dist = np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2)
    gap = dist - radii[i] - radii[j]
    keep = gap <= cutoff
    i, j, delta, dist, gap = i[keep], j[keep], delta[keep], dist[keep], gap[keep]
    found = RobotPairs(i, j, gap, delta / np.maximum(dist, _EPS)[:, None])
    if inputs is not None:
        _share("robots", _Search(*inputs, cutoff, None, found))
    return found


def robot_pairs_within(positions: FloatArray, radii: FloatArray, cutoff: float
                       ) -> RobotPairs:
    """The pairs :func:`robot_pairs` gives for ``cutoff``, in any order and either way
    round (for a caller that takes a minimum over both robots of a pair): the shared
    search's pairs with a gap within ``cutoff`` when one was made at these positions with a
    cut-off at least ``cutoff``, else a search. Which way round a grid finds a pair can
    change its gap's last bit, so a pair within rounding of ``cutoff`` may be in one and
    not the other (the governor's cut-off has a margin for that: such a pair cannot bind)."""
    kept = _shared("robots", positions, radii, cutoff, None)
    if not isinstance(kept, RobotPairs):
        return robot_pairs(positions, radii, cutoff)
    keep = kept.gap <= cutoff
    return RobotPairs(kept.i[keep], kept.j[keep], kept.gap[keep], kept.normal[keep])


_HALF_NEIGHBOURHOOD = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))


def _cell_keys(points: FloatArray, cell: float) -> tuple[IntArray, int]:
    """Grid cell keys of ``points`` (side ``cell``) and the stride between columns (one
    empty cell of margin on every side, so neighbour keys never wrap)."""
    ij = np.floor(points / cell).astype(np.int64)
    ij -= ij.min(axis=0) - 1
    stride = int(ij[:, 1].max()) + 3
    return ij[:, 0] * stride + ij[:, 1], stride


def _in_cells(target: IntArray, by_target: IntArray, sorted_key: IntArray, order: IntArray,
              span: int = 0) -> tuple[IntArray, IntArray]:
    """For each query ``i``, the points whose cell key is in ``target[i] .. target[i] +
    span``: ``(query, point)`` index pairs, queries in index order (``order`` sorts the
    points' keys into ``sorted_key``; ``by_target`` sorts the targets: searching them in
    order is several times faster than in any order)."""
    start = np.empty(len(target), dtype=np.int64)
    stop = np.empty(len(target), dtype=np.int64)
    queries = target[by_target]
    start[by_target] = np.searchsorted(sorted_key, queries, side="left")
    stop[by_target] = np.searchsorted(sorted_key, queries + span if span else queries,
                                      side="right")
    counts = stop - start
    total = int(counts.sum())
    if total == 0:
        return _EMPTY_INDEX, _EMPTY_INDEX
    owner = np.repeat(np.arange(len(target)), counts)
    offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, order[np.repeat(start, counts) + offsets]


def grid_cross_pairs(points: FloatArray, centers: FloatArray, cell: float
                     ) -> tuple[IntArray, IntArray]:
    """Pairs ``(point, center)`` in the same or adjacent grid cells of side ``cell`` (each
    once, in no particular order). The three cells of a column next to each other have
    consecutive keys: one key range per column."""
    keys, stride = _cell_keys(np.concatenate([points, centers]), cell)
    point_key, center_key = keys[: len(points)], keys[len(points):]
    order = np.argsort(center_key, kind="stable")
    sorted_key = center_key[order]
    by_key = np.argsort(point_key, kind="stable")
    found = [_in_cells(point_key + dx * stride - 1, by_key, sorted_key, order, span=2)
             for dx in (-1, 0, 1)]
    return (np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found]))


def grid_candidate_pairs(positions: FloatArray, cell: float) -> tuple[IntArray, IntArray]:
    """Pairs ``i != j`` of points in the same or adjacent grid cells of side ``cell``.

    Points are sorted by cell key; each point looks up the index range of five neighbour
    cells (half of the 3x3 block, so each pair appears once) with ``searchsorted``.
    """
    key, stride = _cell_keys(positions, cell)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    firsts, seconds = [], []
    for dx, dy in _HALF_NEIGHBOURHOOD:
        owner, other = _in_cells(key + dx * stride + dy, order, sorted_key, order)
        if not len(owner):
            continue
        if dx == 0 and dy == 0:
            keep = owner < other
            owner, other = owner[keep], other[keep]
        firsts.append(owner)
        seconds.append(other)
    if not firsts:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    return np.concatenate(firsts), np.concatenate(seconds)
