"""apf_multi.bag.plots: the figures exist, are real images and show what they claim.

The claims are checked against the run itself (the trace read back from a bag written
with mcap-ros2-support's writer): axes ranges cover every trajectory, one trajectory line
(with all its samples) per robot, starts and goals where the run has them, a shaded span
per stuck interval, one separation line per robot pair.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from analysis_bags import DEADLOCK_SCENARIO, TINY_SCENARIO, write_mcap_ros2
from matplotlib.image import imread

from apf_multi.bag.analysis import analyze_bag
from apf_multi.bag.plots import RunView, pair_gaps, write_plots
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario_text

THREE_ROBOTS = """\
name: three
step: 0.1
duration: 6.0
robots:
  - {name: a, start: [0, 0, 0], goal: [8, 0], master: true}
  - {name: b, start: [8, 1, 3.14], goal: [0, 1]}
  - {name: c, start: [4, -6, 1.57], goal: [4, 6]}
obstacles:
  - box: {center: [4, 3], size: [2, 1]}
  - circle: {center: [1, -3], radius: 0.7}
"""


def view(tmp_path, text: str, name: str) -> RunView:
    result = run(parse_scenario_text(text, f"{name}.yaml"))
    recorded, summary = analyze_bag(write_mcap_ros2(tmp_path / f"{name}.mcap", result))
    return RunView(name, recorded.trace, recorded.scenario, recorded.goals, summary)


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("plots")
    return {name: view(tmp, text, name) for name, text in
            (("tiny", TINY_SCENARIO), ("deadlock", DEADLOCK_SCENARIO),
             ("three", THREE_ROBOTS))}


def check_png(path) -> None:
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300
    assert image[..., :3].std() > 0.05  # not a blank canvas


def check_trajectories(ax, v: RunView) -> None:
    tr = v.trace
    names = tr.names
    assert ax["counts"]["trajectory"] == len(names)
    assert ax["counts"]["start"] == ax["counts"]["goal"] == len(names)
    assert ax["counts"].get("obstacle", 0) == v.scenario.obstacles.count
    (x0, x1), (y0, y1) = ax["xlim"], ax["ylim"]
    for i, name in enumerate(names):
        line = ax["artists"][f"trajectory:{name}"]
        assert line["n"] == len(tr.t)
        xs, ys = tr.pose[:, i, 0], tr.pose[:, i, 1]
        assert line["x"] == pytest.approx([xs.min(), xs.max()])
        assert line["y"] == pytest.approx([ys.min(), ys.max()])
        # the axes cover the whole trajectory, its disc and the goal
        r = v.scenario.radii[i]
        assert x0 <= xs.min() - r and xs.max() + r <= x1
        assert y0 <= ys.min() - r and ys.max() + r <= y1
        assert ax["artists"][f"start:{name}"]["x"] == pytest.approx([xs[0], xs[0]])
        assert ax["artists"][f"goal:{name}"]["x"] == pytest.approx([v.goals[i, 0]] * 2)
        assert ax["artists"][f"goal:{name}"]["y"] == pytest.approx([v.goals[i, 1]] * 2)
        assert x0 <= v.goals[i, 0] <= x1 and y0 <= v.goals[i, 1] <= y1


def check_speeds(axes, v: RunView) -> None:
    mine = [a for a in axes if a["run"] == v.label]
    assert len(mine) == len(v.trace.names)
    for i, (ax, name) in enumerate(zip(mine, v.trace.names, strict=True)):
        speed = ax["artists"][f"speed:{name}"]
        assert speed["n"] == len(v.trace.t)
        assert ax["xlim"][0] <= v.trace.t[0] and v.trace.t[-1] <= ax["xlim"][1]
        assert ax["ylim"][0] <= v.trace.v[:, i].min() and v.trace.v[:, i].max() <= ax["ylim"][1]
        stuck = v.summary["robots"][name]["stuck_intervals"]
        assert ax["counts"].get("stuck", 0) == len(stuck)
        master = v.scenario.master_index == i and v.summary["supervisor"]
        assert ("v_min" in ax["artists"]) == master
        if master:
            assert ax["artists"]["v_min"]["y"] == [v.scenario.supervisor.v_min] * 2


def check_separation(ax, v: RunView) -> None:
    n = len(v.trace.names)
    assert ax["counts"].get("separation", 0) == n * (n - 1) // 2
    labels, gaps = pair_gaps(v.trace, v.scenario.radii)
    assert ax["ylim"][0] <= min(0.0, gaps.min()) and gaps.max() <= ax["ylim"][1]
    for p, label in enumerate(labels):
        line = ax["artists"][f"separation:{label}"]
        assert line["n"] == len(v.trace.t)
        assert line["y"] == pytest.approx([gaps[:, p].min(), gaps[:, p].max()])
    assert min(line_y["y"][0] for key, line_y in ax["artists"].items()
               if key.startswith("separation:")) == pytest.approx(v.summary["min_separation"])


@pytest.mark.parametrize("name", ["tiny", "deadlock", "three"])
def test_single_run_figures_show_the_run(tmp_path, views, name):
    v = views[name]
    infos = write_plots([v], tmp_path)
    assert [i.kind for i in infos] == ["trajectories", "speed", "separation"]
    for info in infos:
        check_png(info.path)
    sidecar = json.loads((tmp_path / "plots.json").read_text())
    assert sidecar["runs"] == [name]
    traj, speed, sep = sidecar["figures"]
    assert len(traj["axes"]) == 1 and len(sep["axes"]) == 1
    check_trajectories(traj["axes"][0], v)
    check_speeds(speed["axes"], v)
    check_separation(sep["axes"][0], v)
    # the returned structure is the sidecar
    assert traj["axes"][0]["counts"] == infos[0].axes[0].counts


def test_stuck_intervals_are_shaded(tmp_path, views):
    v = views["deadlock"]
    assert all(r["stuck_intervals"] for r in v.summary["robots"].values())
    infos = write_plots([v], tmp_path)
    for ax in infos[1].axes:
        assert ax.counts["stuck"] == 1


def test_compare_draws_two_runs_side_by_side(tmp_path, views):
    a, b = views["tiny"], views["deadlock"]
    infos = write_plots([a, b], tmp_path)
    traj, speed, sep = (json.loads((tmp_path / "plots.json").read_text())["figures"])
    assert [ax["run"] for ax in traj["axes"]] == ["tiny", "deadlock"]
    for ax, v in zip(traj["axes"], (a, b), strict=True):
        check_trajectories(ax, v)
    assert traj["axes"][0]["xlim"] == traj["axes"][1]["xlim"]  # same scale
    check_speeds(speed["axes"], a)
    check_speeds(speed["axes"], b)
    for ax, v in zip(sep["axes"], (a, b), strict=True):
        check_separation(ax, v)
    wide = imread(infos[0].path)
    single = imread(write_plots([a], tmp_path / "one")[0].path)
    assert wide.shape[1] > 1.5 * single.shape[1]


def test_one_robot_has_no_separation_lines(tmp_path):
    text = """\
name: solo
step: 0.1
duration: 3.0
robots:
  - {name: only, start: [0, 0, 0], goal: [4, 0], master: true}
"""
    v = view(tmp_path, text, "solo")
    infos = write_plots([v], tmp_path / "figs")
    assert infos[2].axes[0].counts.get("separation", 0) == 0
    check_trajectories(json.loads((tmp_path / "figs" / "plots.json").read_text())
                       ["figures"][0]["axes"][0], v)
    assert np.isfinite(infos[0].axes[0].xlim).all()
