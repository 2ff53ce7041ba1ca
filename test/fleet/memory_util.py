"""What a pure logic class keeps as it runs, for the logic tests (no DDS)."""

from __future__ import annotations

import gc
import tracemalloc
from collections.abc import Callable

PACKAGE = [tracemalloc.Filter(True, "*/apf_multi/*")]


def package_growth(run: Callable[[int, int], None], warm: int = 1000, more: int = 2000) -> int:
    """Bytes that what ``apf_multi`` allocated and still holds grew by from after
    ``run(0, warm)`` (bounded structures full) to after ``run(warm, warm + more)``
    (tracemalloc; garbage collected before each look)."""

    def held() -> tracemalloc.Snapshot:
        gc.collect()
        return tracemalloc.take_snapshot().filter_traces(PACKAGE)

    tracemalloc.start()
    try:
        run(0, warm)
        middle = held()
        run(warm, warm + more)
        return sum(d.size_diff for d in held().compare_to(middle, "filename"))
    finally:
        tracemalloc.stop()
