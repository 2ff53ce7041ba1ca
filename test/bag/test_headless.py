"""The headless run's bag: the topics, counts and numbers of the trace, readable by rosbags
and by mcap + mcap-ros2-support; bag folders are made, never overwritten."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bag_read import bag_info, mcap_counts, metadata_counts, read_all, topic_metadata

from apf_multi.bag import messages as msgs
from apf_multi.bag.headless import write_run_bag
from apf_multi.bag.writer import SCENARIO_KEY, SCENARIO_NAME_KEY, SUPERVISOR_KEY
from apf_multi.core.runner import RunResult, run
from apf_multi.core.scenario import parse_scenario_text
from apf_multi.errors import BagError

SCENARIO = """\
name: twobots
# explicit gains: these runs were designed with fixed gains, not the scale-free
# defaults a scenario without gains gets (apf_multi.core.scale)
gains: {k_att: 1.0, eta_obstacle: 100.0, rho0_obstacle: 5.0, eta_robot: 100.0, rho0_robot: 5.0}
control: {k_v: 0.5, k_w: 2.0, goal_tolerance: 0.5}
step: 0.05
duration: 15.0
robots:
  - {name: r1, start: [0.0, 0.0, 0.0], goal: [12.0, 0.0], master: true}
  - {name: r2, start: [0.0, 6.0, 3.0], goal: [12.0, 6.0]}
obstacles:
  - circle: {center: [6.0, 0.5], radius: 1.0}
  - box: {center: [6.0, 6.5], size: [1.0, 1.0]}
supervisor: {enabled: true, v_min: 0.3, d_min: 1.0}
"""


@pytest.fixture(scope="module")
def result() -> RunResult:
    return run(parse_scenario_text(SCENARIO, "twobots.yaml"))


def test_bag_holds_the_trace(result: RunResult, tmp_path: Path) -> None:
    bag = write_run_bag(result, tmp_path / "bag")
    assert bag == tmp_path / "bag"
    trace = result.trace
    n = len(trace.t)
    assert n > 100 and result.supervisor
    topics = read_all(bag)
    counts = {k: len(v) for k, v in topics.items()}
    assert counts == {"/clock": n, "/obstacles": 1, "/r1/odom": n, "/r2/odom": n,
                      "/supervisor/status": n, "/r1/cmd_vel_nav": n - 1,
                      "/r1/cmd_vel": n - 1, "/r2/cmd_vel": n - 1}
    stamps = np.round(trace.t * 1e9).astype(np.int64)
    for i, name in enumerate(trace.names):
        odom = topics[f"/{name}/odom"]
        assert [t for t, _ in odom] == stamps.tolist()
        m = [o for _, o in odom]
        assert all(o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == s
                   for o, s in zip(m, stamps, strict=True))
        assert {o.header.frame_id for o in m} == {"odom"}
        assert {o.child_frame_id for o in m} == {f"{name}/base_link"}
        np.testing.assert_array_equal([o.pose.pose.position.x for o in m], trace.pose[:, i, 0])
        np.testing.assert_array_equal([o.pose.pose.position.y for o in m], trace.pose[:, i, 1])
        yaw = [2 * np.arctan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w) for o in m]
        np.testing.assert_allclose(np.angle(np.exp(1j * (np.array(yaw) - trace.pose[:, i, 2]))),
                                   0, atol=1e-12)
        np.testing.assert_array_equal([o.twist.twist.linear.x for o in m], trace.v[:, i])
        np.testing.assert_array_equal([o.twist.twist.angular.z for o in m], trace.w[:, i])
        cmd = [c for _, c in topics[f"/{name}/cmd_vel"]]
        np.testing.assert_array_equal([c.linear.x for c in cmd], trace.v_cmd[:-1, i])
        np.testing.assert_array_equal([c.angular.z for c in cmd], trace.w_cmd[:-1, i])
    nav = [c for _, c in topics["/r1/cmd_vel_nav"]]
    np.testing.assert_array_equal([c.linear.x for c in nav], trace.v_nav[:-1, 0])
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for _, c in topics["/clock"]]
    assert clock == stamps.tolist()
    markers = topics["/obstacles"][0][1].markers
    assert [(mk.ns, mk.id, mk.type) for mk in markers] == [("circles", 0, 3), ("polygons", 1, 4)]
    assert len(markers[1].points) == 5  # the box's 4 corners, closed


def test_status_replays_the_supervisor(result: RunResult, tmp_path: Path) -> None:
    bag = write_run_bag(result, tmp_path / "bag")
    status = [s for _, s in read_all(bag)["/supervisor/status"]]
    values = [{kv.key: kv.value for kv in s.status[0].values} for s in status]
    assert list(values[0]) == _supervisor_node_keys(result)
    assert {(v["master"], v["enabled"]) for v in values} == {("r1", "true")}
    assert status[0].status[0].name == "apf_multi: supervisor"
    boosted = np.array([v["boosting"] == "true" for v in values])
    np.testing.assert_array_equal(boosted, result.trace.boosted)
    assert int(values[-1]["boosts"]) == result.boosts
    final_distance = np.linalg.norm(result.trace.pose[-1, :, :2] - result.scenario.goals, axis=1)
    reached = [n for n, d in zip(result.trace.names, final_distance, strict=True)
               if d <= result.scenario.control.goal_tolerance]
    assert reached == ["r1"] and result.boosts > 0  # the fixture exercises both
    assert values[-1]["reached"] == ",".join(reached)
    assert values[-1]["done"] == "true"


def test_mcap_reader_decodes_and_counts_match_metadata(result: RunResult,
                                                       tmp_path: Path) -> None:
    bag = write_run_bag(result, tmp_path / "bag")
    assert metadata_counts(bag) == mcap_counts(next(bag.glob("*.mcap")))
    info = bag_info(bag)
    assert info["custom_data"] == {SCENARIO_KEY: SCENARIO, SUPERVISOR_KEY: "true",
                                   SCENARIO_NAME_KEY: "twobots"}
    assert info["duration"]["nanoseconds"] == round(result.trace.t[-1] * 1e9)


def test_parent_folder_gets_named_bags(result: RunResult, tmp_path: Path) -> None:
    parent = tmp_path / "bags"
    parent.mkdir()
    first = write_run_bag(result, parent)
    second = write_run_bag(result, parent)
    assert first.parent == parent and second.parent == parent and first != second
    assert first.name.startswith("twobots_") and (first / f"{first.name}_0.mcap").exists()
    with pytest.raises(BagError):
        write_run_bag(result, first)  # an existing bag is never written into


def test_no_supervisor_and_stamped_commands(tmp_path: Path) -> None:
    scenario = parse_scenario_text(SCENARIO, "twobots.yaml").with_supervisor(False)
    res = run(scenario, max_steps=40)
    bag = write_run_bag(res, tmp_path / "bag", cmd_vel_stamped=True)
    topics = read_all(bag)
    status = [{kv.key: kv.value for kv in s.status[0].values}
              for _, s in topics["/supervisor/status"]]  # the node runs, disabled
    assert {(v["enabled"], v["boosting"], v["boosts"]) for v in status} == {
        ("false", "false", "0")}
    nav = [c.twist.linear.x for _, c in topics["/r1/cmd_vel_nav"]]
    np.testing.assert_array_equal(nav, res.trace.v_cmd[:-1, 0])  # passed through
    cmd = topics["/r2/cmd_vel"]
    assert len(cmd) == len(res.trace.t) - 1
    stamps = [c.header.stamp.sec * 10**9 + c.header.stamp.nanosec for _, c in cmd]
    assert stamps == [t for t, _ in cmd]
    np.testing.assert_array_equal([c.twist.linear.x for _, c in cmd], res.trace.v_cmd[:-1, 1])
    info = bag_info(bag)
    assert info["custom_data"][SUPERVISOR_KEY] == "false"
    assert topic_metadata(info)["/r2/cmd_vel"]["type"] == msgs.TWIST_STAMPED


def test_cli_run_writes_a_bag(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from apf_multi.cli import main

    scenario = tmp_path / "twobots.yaml"
    scenario.write_text(SCENARIO)
    assert main(["run", str(scenario), "--json", "--bag", str(tmp_path / "bags") + "/"]) == 0
    made = list((tmp_path / "bags").iterdir())
    assert len(made) == 1 and (made[0] / "metadata.yaml").exists()
    assert "bag written to" in capsys.readouterr().err


def _supervisor_node_keys(result: RunResult) -> list[str]:
    """The keys the supervisor NODE publishes (its own status(), not a shared constant)."""
    import rclpy
    from rclpy.context import Context

    from apf_multi.nodes.supervisor import SupervisorNode

    context = Context()
    rclpy.init(context=context)
    try:
        node = SupervisorNode(context=context, scenario=result.scenario)
        try:
            return list(node.status())
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_status_no_progress_as_the_supervisor_node_reports_it(tmp_path: Path) -> None:
    """Head-on without the supervisor: both stall; no_progress names them once they have
    come no PROGRESS_STEP closer for PROGRESS_WINDOW, and never before."""
    from analysis_bags import DEADLOCK_SCENARIO

    from apf_multi.bag.headless import PROGRESS_WINDOW

    text = DEADLOCK_SCENARIO.replace("duration: 12.0", "duration: 45.0")
    result = run(parse_scenario_text(text, "headon.yaml"))
    bag = write_run_bag(result, tmp_path / "bag")
    status = read_all(bag)["/supervisor/status"]
    rows = [(t / 1e9, {kv.key: kv.value for kv in s.status[0].values}["no_progress"])
            for t, s in status]
    flagged = [t for t, v in rows if v == "robot1,robot2"]
    assert flagged
    assert all(v == "" for t, v in rows if t <= PROGRESS_WINDOW)
    assert flagged[0] > PROGRESS_WINDOW
