"""Golden runs: what the headless core computed before its redesign, float for float.

Recorded from commit fd64105, then (research's intended changes: stuck relative to the goal
tolerance, deadlocks, scale-free defaults) from main at 8ff55ec, the last commit before the
redesign merged, with this same file.

The redesign of the core (strategies as plug-ins, one stepping loop, typed summaries) must not
change a single number. Each golden is one headless run, stored as

* its summary (``apf-multi run --json``, every key but ``wall_time``),
* ``boosts_run``: the runner's own count of boosted robot-steps,
* ``steps``: trace samples; ``final_pose``: every robot's last pose, as ``float.hex``;
* ``trace_sha256``: a hash of every array of the trace (t, pose, v, w, boosted, v_cmd,
  w_cmd, v_nav), so one bit anywhere in the trajectory shows;
* ``status_sha256`` (runs with a master): a hash of the headless bag's supervisor status
  rows (the paper rule's gating replayed from the trace).

Cases: ``config/case1.yaml`` and ``config/case2.yaml`` with and without supervisor, and every
strategy on seeds of every family (as :func:`apf_multi.core.runner.run` runs them, and as
the sweep runs them, with ``stop_on_deadlock``).

Regenerate (only for an intended behaviour change, saying why in the commit):
``python test/core/goldens.py`` writes ``test/core/data/goldens.json``.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
GOLDEN_FILE = Path(__file__).resolve().parent / "data" / "goldens.json"

FAMILIES = ("corridor", "antipodal", "door", "utrap", "clutter")
STRATEGIES = ("none", "paper", "paper_safe", "vmin_all", "random", "virtual_obstacle",
              "vortex", "vortex_follow")
SEEDS = (0, 1, 2)
SWEEP_SEEDS = (3,)  # with stop_on_deadlock, as the sweep runs them
SWEEP_HOLD = 20.0  # apf_multi.sweep.DEADLOCK_HOLD at fd64105


def cases() -> Iterator[tuple[str, Any, dict[str, Any]]]:
    """``(label, scenario, run keyword arguments)`` of every golden run."""
    from apf_multi.core.families import generate
    from apf_multi.core.scenario import load_scenario, parse_scenario

    for case in ("case1", "case2"):
        s = load_scenario(REPO / "config" / f"{case}.yaml")
        yield f"{case}/supervisor", s, {"supervisor": True}
        yield f"{case}/no_supervisor", s, {"supervisor": False}
    s = load_scenario(REPO / "config/case2.yaml")
    for strategy in STRATEGIES:  # every strategy on the paper's case 2 too
        if strategy != "paper":
            sc = replace(s, supervisor=replace(s.supervisor, strategy=strategy,
                                               enabled=strategy != "none"))
            yield f"case2/{strategy}", sc, {}
    for family in FAMILIES:
        for strategy in STRATEGIES:
            for seed in SEEDS + SWEEP_SEEDS:
                data = generate(family, n=None, seed=seed, strategy=strategy)
                sc = parse_scenario(data, f"<{data['name']}>")
                kwargs = {"stop_on_deadlock": SWEEP_HOLD} if seed in SWEEP_SEEDS else {}
                yield f"{family}/{strategy}/{seed}", sc, kwargs


def _hash(arrays: list[np.ndarray | None]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def record(scenario: Any, **kwargs: Any) -> dict[str, Any]:
    """The golden record of one run of the current code."""
    from apf_multi.bag.headless import _status_rows
    from apf_multi.core.metrics import summarize
    from apf_multi.core.runner import run

    result = run(scenario, **kwargs)
    # summarize's own call, so that the code before the redesign records goldens too
    summary = summarize(result.trace, scenario, result.supervisor, result.wall_time)
    summary = summary.to_dict() if hasattr(summary, "to_dict") else summary
    summary.pop("wall_time")
    tr = result.trace
    out: dict[str, Any] = {
        "summary": summary,
        "boosts_run": int(result.boosts),
        "steps": len(tr.t),
        "final_pose": [[float(x).hex() for x in row] for row in tr.pose[-1]],
        "trace_sha256": _hash([tr.t, tr.pose, tr.v, tr.w, tr.boosted, tr.v_cmd, tr.w_cmd,
                               tr.v_nav]),
    }
    if scenario.master_index is not None:
        dist = np.linalg.norm(tr.pose[:, :, :2] - scenario.goals[None, :, :], axis=2)
        rows = json.dumps(_status_rows(result, dist), sort_keys=True)
        out["status_sha256"] = hashlib.sha256(rows.encode()).hexdigest()
    return out


def main() -> int:
    goldens = {label: record(s, **kw) for label, s, kw in cases()}
    GOLDEN_FILE.parent.mkdir(exist_ok=True)
    GOLDEN_FILE.write_text(json.dumps(goldens, indent=1, sort_keys=True) + "\n",
                           encoding="utf-8")
    print(f"wrote {len(goldens)} goldens to {GOLDEN_FILE}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
