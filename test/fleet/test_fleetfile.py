"""Fleet files: the contract in PLAN.md, validated like a scenario (file: field: reason)."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import pytest
import yaml
from yaml_edit import mutated

from apf_multi.core import strategies
from apf_multi.core.runner import run
from apf_multi.core.scale import fleet_parameters
from apf_multi.core.scenario import ScenarioError
from apf_multi.fleet import load_fleet, parse_fleet
from apf_multi.fleet.fleetfile import parse_fleet_text

REPO = Path(__file__).resolve().parents[2]
FLEETS = REPO / "config" / "fleets"
DIFF_DRIVE = FLEETS / "diff_drive.yaml"
README_FLEET_MARKER = "<!-- fleet-file -->"
"""README's fleet file block (section "Real robots: a fleet file") follows this marker."""


def diff_drive_data() -> dict:
    return yaml.safe_load(DIFF_DRIVE.read_text())


def mutate(path: list, value, delete: bool = False) -> dict:
    return mutated(diff_drive_data(), path, value, delete)


def test_diff_drive_is_the_fleet_of_issue_9():
    f = load_fleet(DIFF_DRIVE)
    assert f.names == ["robot1", "robot2", "robot3"] and f.frame == "map"
    assert f.pose_source == "odom" and f.scenario.master_index == 0
    origins = {"robot1": (0, 0, 0), "robot2": (3, 3, -math.pi / 2), "robot3": (6, 2.5, math.pi)}
    goals = {"robot1": (6, 0), "robot2": (3, -3), "robot3": (0.5, 2.5)}
    for spec in f.scenario.robots:
        w = f.robot(spec.name)
        assert spec.radius == 0.3 and spec.v_max == 0.5
        assert w.odom_topic == f"/{spec.name}/diff_drive_controller/odom"
        assert w.cmd_vel_topic == f"/{spec.name}/diff_drive_controller/cmd_vel" and w.stamped
        assert (w.odom_frame, w.base_frame) == (f"{spec.name}/odom", f"{spec.name}/base_link")
        assert w.odom_origin == pytest.approx(origins[spec.name])
        assert spec.start == pytest.approx(origins[spec.name])  # start defaults to the origin
        assert spec.goal == pytest.approx(goals[spec.name])
        assert w.qos("odom") == "reliable" and w.qos("cmd_vel") == "reliable"
    assert f.scenario.obstacle_specs == ({"circle": {"center": [1.5, -1.5], "radius": 0.4}},)
    sup = f.scenario.supervisor
    assert sup.enabled and sup.strategy == "paper"
    assert f.planner_output("robot1") == "/robot1/cmd_vel_nav"
    assert f.planner_output("robot2") == "/robot2/diff_drive_controller/cmd_vel"
    assert f.planner_strategy() == strategies.NONE  # paper runs in the supervisor node


def test_gains_left_out_are_the_scale_free_ones():
    s = load_fleet(DIFF_DRIVE).scenario
    p = fleet_parameters(s.radii, s.limits.v_max, s.limits.a_max, s.limits.w_max)
    assert s.gains.rho0_robot == p.gains.rho0_robot < 2.0  # not the paper's 6 m
    assert s.gains.rho0_obstacle == p.gains.rho0_obstacle < 1.0  # not 3 m
    assert s.control.goal_tolerance == p.control.goal_tolerance < 0.5
    assert s.supervisor.v_min < 0.5  # below the robots' v_max


def test_diff_drive_fleet_headless_all_arrive_without_contact():
    """The fleet run as a scenario (starts = odom origins) with the file's strategy."""
    summary = run(load_fleet(DIFF_DRIVE).scenario).summary()
    assert all(r.reached for r in summary.robots.values()), summary.to_dict()
    assert summary.collisions == 0 and summary.min_separation > 0


@pytest.mark.parametrize("name", ["nav2", "mocap"])
def test_nav2_and_mocap_examples(name):
    f = load_fleet(FLEETS / f"{name}.yaml")
    w = f.robot("robot1")
    assert not w.stamped and w.cmd_vel_topic == "/robot1/cmd_vel"
    assert w.odom_topic == "/robot1/odom"
    if name == "nav2":
        assert f.pose_source == "localization" and w.pose_topic == "/robot1/amcl_pose"
    else:
        assert f.pose_source == "mocap" and f.poses_topic == "/robot_poses"
        assert f.poses_qos == "best_effort"
    summary = run(f.scenario).summary()
    assert all(r.reached for r in summary.robots.values()) and summary.collisions == 0


def test_per_robot_overrides_and_defaults():
    data = diff_drive_data()
    data["robots"][2].update({"command": "twist", "topics": {"cmd_vel": "/r3/cmd"},
                              "qos": {"odom": "best_effort"}, "frames": {"odom": "odom"}})
    del data["fleet"]["frames"]
    f = parse_fleet(data, "x.yaml")
    r3, r1 = f.robot("robot3"), f.robot("robot1")
    assert (r3.stamped, r3.cmd_vel_topic, r3.qos("odom"), r3.odom_frame) == (
        False, "/r3/cmd", "best_effort", "odom")
    assert (r1.stamped, r1.qos("odom"), r1.odom_frame, r1.base_frame) == (
        True, "reliable", "robot1/odom", "robot1/base_link")
    with pytest.raises(KeyError, match="robot9"):
        f.robot("robot9")


def test_supervisor_off_or_a_planner_strategy_wires_the_master_straight():
    off = parse_fleet(mutate(["supervisor", "enabled"], False))
    assert off.planner_output("robot1") == "/robot1/diff_drive_controller/cmd_vel"
    vortex = parse_fleet(mutate(["supervisor", "strategy"], "vortex"))
    assert vortex.planner_output("robot1") == "/robot1/diff_drive_controller/cmd_vel"
    assert vortex.planner_strategy() == "vortex"


def _robots_without_origin() -> dict:
    data = mutate(["fleet", "pose_source"], "localization")
    for r in data["robots"]:
        r["start"] = r.pop("odom_origin")
    return data


BAD = {
    "no fleet section": (mutate(["fleet"], None, delete=True), "fleet", "is required"),
    "unknown fleet key": (mutate(["fleet", "speed"], 1), "fleet.speed", "unknown key"),
    "bad pose source": (mutate(["fleet", "pose_source"], "gps"), "fleet.pose_source",
                        "one of odom, localization, mocap"),
    "bad command": (mutate(["fleet", "command"], "ackermann"), "fleet.command", "one of"),
    "relative topic": (mutate(["fleet", "topics", "odom"], "{name}/odom"),
                       "fleet.topics.odom", "absolute"),
    "other placeholder": (mutate(["fleet", "topics", "odom"], "/{robot}/odom"),
                          "fleet.topics.odom", "only {name}"),
    "shared topic": (mutate(["fleet", "topics", "cmd_vel"], "/cmd_vel"),
                     "robots[1].topics.cmd_vel", "also robot1's"),
    "odom is cmd_vel": (mutate(["fleet", "topics", "cmd_vel"],
                               "/{name}/diff_drive_controller/odom"),
                        "robots[0].topics.cmd_vel", "both for odometry and for commands"),
    "bad qos": (mutate(["fleet", "qos", "odom"], "sometimes"), "fleet.qos.odom", "one of"),
    "frame with slash": (mutate(["fleet", "frames", "odom"], "/{name}/odom"),
                         "fleet.frames.odom", "no leading /"),
    "bad fleet frame": (mutate(["fleet", "frame"], ""), "fleet.frame", "frame id"),
    "missing origin": (mutate(["robots", 1, "odom_origin"], None, delete=True),
                       "robots[1].odom_origin", "no shared frame"),
    "short origin": (mutate(["robots", 1, "odom_origin"], [3, 3]), "robots[1].odom_origin",
                     "list of 3"),
    "nan origin": (mutate(["robots", 1, "odom_origin"], [3, float("nan"), 0]),
                   "robots[1].odom_origin[1]", "finite"),
    "origin in the pillar": (mutate(["robots", 1, "odom_origin"], [1.5, -1.5, 0]),
                             "robots[1].odom_origin", "inside obstacle"),
    "robot topic kind": (mutate(["robots", 0, "topics"], {"poses": "/p"}),
                         "robots[0].topics.poses", "unknown key"),
    "scenario error passes": (mutate(["robots", 0, "v_max"], -1), "robots[0].v_max", "positive"),
    "unknown top key": (mutate(["speed"], 3), "speed", "unknown key"),
    "bad timeout": (mutate(["fleet", "timeout"], 0), "fleet.timeout", "positive"),
    "bad unknown_neighbour": (mutate(["fleet", "unknown_neighbour"], "go"),
                              "fleet.unknown_neighbour", "one of stop, cap"),
    "no start without origin": (
        (lambda d: (d["robots"][0].pop("start"), d)[1])(_robots_without_origin()),
        "robots[0].start", "required"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_each_validation_error_names_field_and_reason(case):
    data, field, reason = BAD[case]
    with pytest.raises(ScenarioError) as err:
        parse_fleet(copy.deepcopy(data), "bad.yaml")
    assert (err.value.source, err.value.field) == ("bad.yaml", field), str(err.value)
    assert reason in err.value.reason
    assert "\n" not in str(err.value) and str(err.value).startswith(f"bad.yaml: {field}: ")


def test_localization_fleet_needs_no_origin():
    f = parse_fleet(_robots_without_origin())
    assert f.robot("robot2").odom_origin == (0.0, 0.0, 0.0)
    assert f.scenario.robots[1].start == pytest.approx((3, 3, -math.pi / 2))


def test_yaml_problems_are_one_line(tmp_path):
    with pytest.raises(ScenarioError, match="duplicate key"):
        parse_fleet_text("fleet: {}\nfleet: {}\n", "d.yaml")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        parse_fleet_text("fleet: !!python/object/apply:os.system ['true']\n", "e.yaml")
    with pytest.raises(ScenarioError, match="nested more than"):
        parse_fleet_text("fleet: " + "[" * 40 + "]" * 40, "n.yaml")
    with pytest.raises(ScenarioError) as err:
        load_fleet(tmp_path / "nope.yaml")
    assert err.value.field == "file" and "does not exist" in err.value.reason


def test_a_plain_scenario_is_not_a_fleet():
    with pytest.raises(ScenarioError) as err:
        load_fleet(REPO / "config" / "case2.yaml")
    assert err.value.field == "fleet"


def readme_fleet_block() -> str:
    """The fenced YAML block after README's :data:`README_FLEET_MARKER`."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    at = text.find(README_FLEET_MARKER)
    assert at >= 0, f"README.md has no {README_FLEET_MARKER} block"
    block = re.match(r"\s*```yaml\n(.*?)```", text[at + len(README_FLEET_MARKER):], re.S)
    assert block, f"no ```yaml block right after {README_FLEET_MARKER}"
    return block.group(1)


def test_readme_fleet_block_loads_and_is_diff_drive_yaml(tmp_path):
    """README shows config/fleets/diff_drive.yaml with the two defaults it leaves out
    written out: the block must load as a fleet file and hold the file's data."""
    path = tmp_path / "diff_drive.yaml"
    path.write_text(readme_fleet_block(), encoding="utf-8")
    shown = load_fleet(path)  # not valid YAML / not a valid fleet: ScenarioError here
    file = load_fleet(DIFF_DRIVE)
    assert (shown.timeout, shown.unknown_neighbour) == (file.timeout, file.unknown_neighbour)
    assert shown.robots == file.robots and shown.scenario.robots == file.scenario.robots
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    expected = diff_drive_data()
    expected["fleet"] = {**expected["fleet"], "timeout": 0.5, "unknown_neighbour": "stop"}
    assert data == expected
