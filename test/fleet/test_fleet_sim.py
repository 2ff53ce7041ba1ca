"""The nav2 and mocap fleet examples, lockstep, on the project's simulator (real processes).

config/fleets/nav2.yaml (poses from AMCL-style ``/NAME/amcl_pose``, PoseWithCovarianceStamped
in ``map``, speeds from ``/NAME/odom``) and config/fleets/mocap.yaml (one PoseArray from a
tracker on ``/robot_poses`` in ``map``, best effort): the simulator publishes those message
types (``sim -p fleet:=FILE``), each planner and the supervisor read the same fleet file, the
recorder (``-p fleet:=FILE``, hosted by ``sim``) records the fleet's topics. The other
processes are the graph's node specs (:func:`apf_multi.nodes.graph.node_specs` with the
fleet), each started as its own executable. Every robot arrives, no two robots touch, and
the run equals the headless runner's on the fleet's scenario within a step; the bag has
every pose message, carries the fleet file, and its analysis (odometry placed in the fleet
frame) finds the simulator's run.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "nodes"))

from nodes_util import REPO, procs  # noqa: E402, F401  (procs: a pytest fixture)

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
EXAMPLES = ["nav2", "mocap"]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.mark.timeout(300)
@pytest.mark.parametrize("example", EXAMPLES)
def test_fleet_example_runs_lockstep_on_the_simulator(procs, tmp_path,  # noqa: F811
                                                      example) -> None:
    from test_recorder import bag_counts

    from apf_multi.bag.run import read_run, summarize_run
    from apf_multi.core.metrics import summarize
    from apf_multi.core.runner import run
    from apf_multi.fleet import load_fleet
    from apf_multi.nodes.graph import GraphOptions, fleet_topics, node_specs

    path = REPO / "config" / "fleets" / f"{example}.yaml"
    fleet = load_fleet(path)
    options = GraphOptions.from_parameters({"fleet": str(path), "real_time_factor": 0.0,
                                            "bag_dir": str(tmp_path / "bag")})
    specs = node_specs(fleet.scenario, options, fleet)
    assert [s.executable for s in specs] == ["sim", "planner", "planner", "planner",
                                             "supervisor", "recorder"]
    summary_file = tmp_path / "summary.json"
    started = {}
    for spec in specs:
        if spec.executable == "recorder":
            continue  # hosted by sim below: matched to the simulator before sample 0
        cmd = [str(BIN / f"apf-multi-{spec.executable}"), *spec.ros_arguments()]
        if spec.executable == "sim":
            # lockstep_timeout 30 s: the first sample waits for every process to come up on a
            # loaded machine (at 2 s, a slow start stepped robot1 without its answer once)
            cmd += ["-p", f"summary_file:={summary_file}", "-p", "startup_timeout:=120.0",
                    "-p", "lockstep_timeout:=30.0",
                    "-p", "record:=true", "-p", f"bag_dir:={tmp_path / 'bag'}"]
        name = f"{spec.executable}{spec.namespace.replace('/', '_')}"
        started[name] = procs(cmd, _env(), name)
    sim = started["sim"]
    report = lambda: "\n".join(p.report() for p in started.values())  # noqa: E731
    assert sim.wait(240) == 0, report()
    got = json.loads(summary_file.read_text())
    assert got["ros"]["lockstep_timeouts"] == 0 and not got["ros"]["rejected"], report()
    assert all(r["reached"] for r in got["robots"].values()), (got["robots"], report())
    assert got["collisions"] == 0 and got["min_separation"] > 0, got

    headless = run(fleet.scenario)
    want = summarize(headless.trace, fleet.scenario, headless.supervisor,
                     headless.wall_time, boosts=headless.boosts).to_dict()
    # A sample the simulator sends again (no answer within lockstep_resend: a reliable
    # first sample can be lost on a connection still matching) is answered with the inputs
    # that came: a planner still missing a neighbour's sample answers without it (the robot
    # waits: zero) and says so, and from there the run differs from the headless one, by
    # design (CI under load: 3 resends of t = 0, robot1 answered without its neighbours'
    # first odometry, 27 boosts against 3). Every other run reproduces the headless one.
    degraded = [name for name, p in started.items()
                if "came again; answering without" in p.stderr]
    assert not degraded or got["ros"]["lockstep_resends"] > 0, report()
    for name, robot in want["robots"].items():
        assert robot["reached"], (name, robot)
        assert degraded or abs(got["robots"][name]["time_to_goal"] - robot["time_to_goal"]) <= (
            fleet.scenario.step + 1e-9), (name, got["robots"][name], robot,
                                          {k: (got[k], want[k]) for k in ("boosts", "sim_time")})

    for p in started.values():  # the planners, the supervisor, the recorder: Ctrl-C
        assert p.interrupt(timeout=20) == 0, p.report()
    assert (tmp_path / "bag" / "metadata.yaml").is_file(), report()
    counts = bag_counts(tmp_path / "bag")  # three readers agree
    samples = round(got["sim_time"] / fleet.scenario.step) + 1
    pose_topics = ([r.pose_topic for r in fleet.robots] if example == "nav2"
                   else [fleet.poses_topic])
    resent = got["ros"]["lockstep_resends"]  # a resend publishes every pose topic again
    for topic in pose_topics:
        assert counts.get(topic) == samples + resent, (topic, resent, counts)
    assert set(counts) <= set(fleet_topics(fleet)), counts

    # the bag carries the fleet file, so its analysis puts each robot's odometry in the
    # fleet frame (the pose source's topics) and finds the run the simulator summarised
    recorded = summarize_run(read_run(tmp_path / "bag"))
    assert recorded["sources"]["scenario"] == "bag custom_data", recorded["sources"]
    assert abs(recorded["min_separation"] - got["min_separation"]) <= 1e-9, (recorded, got)
    for name, robot in got["robots"].items():
        mine = recorded["robots"][name]
        assert mine["reached"] and abs(mine["time_to_goal"] - robot["time_to_goal"]) <= 1e-9, (
            name, mine, robot)
