"""Success by robot size: a sweep's ``results.csv`` split by the radius of each run's robot.

The families draw the radius per scenario (log-uniform 0.2-2 m); a sweep's rows do not carry
it, so it is regenerated from (family, seed) (a family is deterministic per seed; nothing is
simulated). The robot that sets a row's size is ``robot1`` (the master; in ``hetero`` the
fleet's sizes differ, and robot1's is used). The paper's cases (one size) are left out.

    python benchmarks/bench_sizes.py [results/families/results.csv]

prints, per strategy, the success rate (successes/runs) in three radius bins (log thirds of
0.2-2 m), over every generated family.
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

BINS = ((0.2, 0.43), (0.43, 0.93), (0.93, 2.0))


def main(argv: list[str] | None = None) -> int:
    from apf_multi.core.families import generate

    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0] if args else "results/families/results.csv")
    rows = list(csv.DictReader(path.open(newline="")))
    radius: dict[tuple[str, str], float] = {}
    tally: dict[tuple[str, int], list[int]] = defaultdict(lambda: [0, 0])
    strategies = list(dict.fromkeys(r["strategy"] for r in rows))
    for r in rows:
        if r["family"] in ("case1", "case2"):
            continue
        key = (r["family"], r["seed"])
        if key not in radius:
            data = generate(r["family"], n=int(r["n"]), seed=int(r["seed"]))
            first = data["robots"][0]
            radius[key] = float(first.get("radius", data["defaults"]["radius"]))
        k = next(i for i, (lo, hi) in enumerate(BINS) if radius[key] <= hi)
        cell = tally[(r["strategy"], k)]
        cell[0] += int(r["success"])
        cell[1] += 1
    heads = [f"r {lo:g}-{hi:g} m" for lo, hi in BINS]
    print("| strategy | " + " | ".join(heads) + " |")
    print("|---|" + "---:|" * len(BINS))
    for s in strategies:
        cells = []
        for k in range(len(BINS)):
            ok, n = tally[(s, k)]
            cells.append(f"{100 * ok / n:.0f} % ({ok}/{n})" if n else "")
        print(f"| {s} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
