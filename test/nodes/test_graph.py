"""The installed executables over real DDS, found the way ``ros2 run`` finds them.

``colcon_prefix`` (test/conftest.py) builds the package with colcon; the tests run
``<prefix>/lib/apf_multi/{sim,planner,supervisor}`` as child processes (own process group,
killed at the end) and look at the graph from this process, a separate DDS participant.
The scenario is config/case2.yaml (the paper's case 2, where the supervisor gets both robots
through); if it is missing, a small two-robot scenario written here.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
from nodes_util import REPO, Ros, reliable

pytestmark = pytest.mark.ros

CASE2 = REPO / "config" / "case2.yaml"
FALLBACK = """\
name: pair
step: 0.05
duration: 60.0
robots:
  - {name: robot1, start: [0.0, 0.0, 0.0], goal: [12.0, 1.0], master: true}
  - {name: robot2, start: [12.0, -1.0, 3.14159], goal: [0.0, -1.0]}
obstacles:
  - circle: {center: [6.0, 6.0], radius: 1.0}
  - box: {center: [6.0, -7.0], size: [2.0, 1.0]}
supervisor: {enabled: true, v_min: 0.3, d_min: 1.0}
"""


@pytest.fixture
def scenario_path(tmp_path: Path) -> Path:
    if CASE2.is_file():
        return CASE2
    path = tmp_path / "pair.yaml"
    path.write_text(FALLBACK, encoding="utf-8")
    return path


def _env(prefix) -> dict[str, str]:
    env = dict(prefix.env)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        env[key] = os.environ[key]
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _headless(path: Path) -> dict:
    from apf_multi.core.metrics import summarize
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import load_scenario

    scenario = load_scenario(path)
    result = run(scenario)
    return summarize(result.trace, scenario, result.supervisor, result.wall_time,
                     boosts=result.boosts).to_dict()


def _ros_args(**params) -> list[str]:
    out = ["--ros-args"]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out += ["-p", f"{name}:={text}"]
    return out


@pytest.mark.timeout(240)
@pytest.mark.parametrize("mode", ["twist_recorded", "stamped"])
def test_sim_runs_the_scenario_like_the_headless_runner(colcon_prefix, procs, tmp_path,
                                                        scenario_path, mode) -> None:
    """`sim` (lockstep, exit_when_done) brings both robots in, with the headless summary."""
    stamped = mode == "stamped"
    recorded = mode == "twist_recorded"
    summary_file = tmp_path / "summary.json"
    bag = tmp_path / "bag"
    sim = procs([str(colcon_prefix.exe("sim")), *_ros_args(
        scenario=scenario_path, real_time_factor=0.0, cmd_vel_stamped=stamped,
        record=recorded, bag_dir=bag, summary_file=summary_file)],
        _env(colcon_prefix), "sim")
    assert sim.wait(180) == 0, sim.report()
    printed = json.loads(sim.stdout)
    assert printed == json.loads(summary_file.read_text())
    want = _headless(scenario_path)
    assert printed["ros"]["lockstep"] and printed["ros"]["lockstep_timeouts"] == 0, sim.report()
    for key, value in want.items():
        if key != "wall_time":
            assert printed[key] == value, f"{key}: ROS {printed[key]} vs headless {value}"
    if scenario_path == CASE2:
        assert all(r["reached"] for r in printed["robots"].values()), printed["robots"]
    if recorded:
        assert (bag / "metadata.yaml").is_file(), sim.report()
        assert printed["bag"] == str(bag)
        _check_recorded_bag(bag, scenario_path, printed, want)


def _check_recorded_bag(bag, scenario_path, printed: dict, want: dict) -> None:
    """The bag of the ROS run: both readers decode every message, the counts are what the
    graph published, and its analysis equals the headless summary on every key."""
    from test_recorder import bag_counts

    from apf_multi.bag.analysis import analyze_bag
    from apf_multi.core.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    counts = bag_counts(bag)  # rosbags AnyReader == mcap + mcap_ros2 decoder == metadata
    samples = round(printed["sim_time"] / scenario.step) + 1
    master = scenario.names[scenario.master_index]
    for name in scenario.names:
        assert counts[f"/{name}/odom"] == samples, (name, counts)
        assert counts[f"/{name}/cmd_vel"] in (samples - 1, samples), (name, counts)
    assert counts[f"/{master}/cmd_vel_nav"] == counts[f"/{master}/cmd_vel"]
    assert counts["/obstacles"] == 1 and counts["/clock"] >= samples
    _, analysed = analyze_bag(bag)
    for key, value in want.items():
        if key != "wall_time":
            assert analysed[key] == value, f"{key}: bag {analysed[key]} vs headless {value}"


EXPECTED_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/obstacles": "visualization_msgs/msg/MarkerArray",
    "/robot_poses": "geometry_msgs/msg/PoseArray",
    "/supervisor/status": "diagnostic_msgs/msg/DiagnosticArray",
}


@pytest.mark.timeout(120)
def test_topics_and_types_seen_from_another_process(colcon_prefix, procs, scenario_path
                                                    ) -> None:
    """The running graph has every topic with its type, latched obstacles, REP 105 frames."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    from apf_multi.core.scenario import load_scenario
    from apf_multi.nodes import conversions as conv

    scenario = load_scenario(scenario_path)
    names = scenario.names
    master = names[scenario.master_index]
    expected = dict(EXPECTED_TYPES)
    for name in names:
        expected[f"/{name}/odom"] = "nav_msgs/msg/Odometry"
        expected[f"/{name}/cmd_vel"] = "geometry_msgs/msg/Twist"
        expected[f"/{name}/goal_pose"] = "geometry_msgs/msg/PoseStamped"
    expected[f"/{master}/cmd_vel_nav"] = "geometry_msgs/msg/Twist"

    sim = procs([str(colcon_prefix.exe("sim")), *_ros_args(
        scenario=scenario_path, real_time_factor=1.0, record=False)],
        _env(colcon_prefix), "sim")
    ros = Ros()
    try:
        probe = ros.node("graph_probe")
        got: dict[str, list] = {"odom": [], "obstacles": [], "status": []}
        probe.create_subscription(Odometry, f"/{names[0]}/odom", got["odom"].append,
                                  reliable())
        probe.create_subscription(DiagnosticArray, "/supervisor/status", got["status"].append,
                                  reliable())
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def types() -> dict[str, list[str]]:
            return dict(probe.get_topic_names_and_types())

        def complete() -> bool:
            seen = types()
            return all(seen.get(t) == [ty] for t, ty in expected.items())

        def wrong() -> dict[str, list[str] | None]:
            seen = types()
            return {t: seen.get(t) for t, ty in expected.items() if seen.get(t) != [ty]}

        assert ros.wait(complete, timeout=45), f"missing/wrong: {wrong()}\n{sim.report()}"
        # joins late on purpose: the obstacles must still come (transient local)
        probe.create_subscription(MarkerArray, "/obstacles", got["obstacles"].append, latched)
        assert ros.wait(lambda: got["obstacles"] and len(got["odom"]) >= 3 and got["status"],
                        timeout=20), ({k: len(v) for k, v in got.items()}, sim.report())
        specs = conv.markers_to_specs(got["obstacles"][0], "odom")
        want = conv.obstacles_to_markers(scenario.obstacles, scenario.obstacle_specs, "odom")
        assert specs == conv.markers_to_specs(want, "odom")
        assert len(specs) == scenario.obstacles.count
        [info] = probe.get_publishers_info_by_topic("/obstacles")
        assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        odom = got["odom"][-1]
        assert odom.header.frame_id == "odom"
        assert odom.child_frame_id == f"{names[0]}/base_link"
        assert conv.stamp_to_ns(odom.header.stamp) > 0
        keys = {kv.key for kv in got["status"][-1].status[0].values}
        assert keys >= {"master", "boosting", "boosts", "done", "stuck", "reached"}
    finally:
        ros.close()
    assert sim.interrupt(timeout=20) == 0, sim.report()
    printed = json.loads(sim.stdout)
    assert printed["ros"]["finish_reason"] == "interrupted"
    assert printed["sim_time"] > 0


@pytest.mark.timeout(240)
def test_separate_processes_in_lockstep_match_the_headless_runner(
        colcon_prefix, procs, tmp_path, scenario_path) -> None:
    """Simulator, each planner and the supervisor as processes of their own: same outcome,
    per-robot time to goal equal to the headless runner's within one step."""
    from apf_multi.core.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    env = _env(colcon_prefix)
    summary_file = tmp_path / "summary.json"
    master = scenario.master_index
    common = {"scenario": scenario_path, "use_sim_time": True}
    others = []
    for i, name in enumerate(scenario.names):
        # the first planner follows its neighbours' odometry, the others /robot_poses
        poses = {"robot_poses_topic": "/robot_poses"} if i else {}
        others.append(procs([str(colcon_prefix.exe("planner")), *_ros_args(
            **common, **poses, lockstep=True,
            cmd_vel_topic="cmd_vel_nav" if i == master else "cmd_vel"), "-r", f"__ns:=/{name}"],
            env, f"planner_{name}"))
    others.append(procs([str(colcon_prefix.exe("supervisor")), *_ros_args(**common)], env,
                        "supervisor"))
    sim = procs([str(colcon_prefix.exe("sim")), *_ros_args(
        scenario=scenario_path, real_time_factor=0.0, planners=False, supervisor=False,
        record=False, summary_file=summary_file, startup_timeout=60.0)], env, "sim")
    for _ in range(180):
        if sim.wait(1.0) is not None:
            break
        dead = [p for p in others if p.popen.poll() is not None]
        assert not dead, "\n".join(p.report() for p in dead)
    assert sim.popen.poll() == 0, sim.report() + "\n".join(p.report() for p in others)
    printed = json.loads(summary_file.read_text())
    want = _headless(scenario_path)
    for name, robot in want["robots"].items():
        got = printed["robots"][name]
        assert got["reached"] == robot["reached"], (name, got, sim.report())
        if robot["reached"]:
            assert abs(got["time_to_goal"] - robot["time_to_goal"]) <= scenario.step + 1e-9, (
                name, got["time_to_goal"], robot["time_to_goal"], sim.report())
    assert printed["boosts"] == want["boosts"], "count from /supervisor/status"
    assert printed["supervisor"] is True


@pytest.mark.timeout(120)
def test_planner_executable_in_a_namespace(colcon_prefix, procs, tmp_path) -> None:
    """`planner --ros-args -r __ns:=/alpha`: robot name from the namespace (its goal comes
    from the scenario), topics under /alpha."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from nodes_util import odometry

    path = tmp_path / "ns.yaml"
    path.write_text("""\
name: ns
robots:
  - {name: beta, start: [0.0, 30.0, 0.0], goal: [0.0, 40.0], master: true}
  - {name: alpha, start: [0.0, 0.0, 0.0], goal: [0.0, 20.0]}
""", encoding="utf-8")
    planner = procs([str(colcon_prefix.exe("planner")), *_ros_args(
        scenario=path, control_rate=50.0, odom_timeout=5.0), "-r", "__ns:=/alpha"],
        _env(colcon_prefix), "planner")
    ros = Ros()
    try:
        probe = ros.node("ns_probe")
        odom_pub = probe.create_publisher(Odometry, "/alpha/odom", reliable())
        cmds: list[tuple[float, float]] = []
        probe.create_subscription(Twist, "/alpha/cmd_vel",
                                  lambda m: cmds.append((m.linear.x, m.angular.z)), reliable())
        assert ros.wait(lambda: odom_pub.get_subscription_count() > 0, timeout=30), \
            planner.report()
        # the neighbour is heard too: a planner never drives past a robot it has not heard
        beta_pub = probe.create_publisher(Odometry, "/beta/odom", reliable())

        def publish() -> None:
            odom_pub.publish(odometry(0.0, 0.0, 0.0))
            beta_pub.publish(odometry(0.0, 30.0, 0.0))

        timer = probe.create_timer(0.05, publish)
        # heading 0, goal straight up (+y, the scenario's alpha goal): turn left, v ~ 0
        assert ros.wait(lambda: len(cmds) > 5 and cmds[-1][1] > 1.0, timeout=20), (
            cmds[-5:], planner.report())
        probe.destroy_timer(timer)
        def node_names() -> list[str]:
            return [ns.rstrip("/") + "/" + n for n, ns in probe.get_node_names_and_namespaces()]

        # node names travel on their own discovery topic, which can lag the data topics
        assert ros.wait(lambda: "/alpha/planner" in node_names(), timeout=15), node_names()
        topics = dict(probe.get_topic_names_and_types())
        assert "/cmd_vel" not in topics and "/odom" not in topics
        assert topics["/alpha/cmd_vel"] == ["geometry_msgs/msg/Twist"]
        assert "/beta/odom" in topics, "neighbour odometry from the scenario's robots"
    finally:
        ros.close()
    assert planner.interrupt(timeout=20) == 0, planner.report()


# -- one description of the graph (NodeSpec) for `sim` and the launch file ------------------

LAUNCH_ARGS = {"scenario": str(CASE2), "real_time_factor": "0.0", "supervisor": "true",
               "record": "true", "cmd_vel_stamped": "false", "simulator": "true",
               "control_rate": "20.0"}


def _launch_module():
    """launch/apf_multi.launch.py imported as it is (no launch package here: its launch
    imports are guarded, the spec builder needs none)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("apf_multi_launch_plain",
                                                  REPO / "launch" / "apf_multi.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_launch_file_starts_the_node_specs_of_sim() -> None:
    """The launch file's nodes are :func:`node_specs` of its arguments: the same planner
    wiring as ``sim`` hosts (strategy, lockstep, the master's cmd_vel_nav, /robot_poses)."""
    from apf_multi.core.scenario import load_scenario
    from apf_multi.nodes.graph import GraphOptions, node_specs

    specs = _launch_module().node_specs_for(LAUNCH_ARGS)
    scenario = load_scenario(CASE2)
    options = GraphOptions.from_text(LAUNCH_ARGS, exit_when_done=False)
    assert specs == node_specs(scenario, options)
    assert [(s.executable, s.name, s.namespace) for s in specs] == [
        ("sim", None, ""), ("planner", "planner", "/robot1"), ("planner", "planner", "/robot2"),
        ("supervisor", "supervisor", ""), ("recorder", "recorder", "")]
    sim, planner1, planner2 = specs[:3]
    assert sim.parameters["planners"] is False and sim.parameters["real_time_factor"] == 0.0
    assert planner1.parameters["cmd_vel_topic"] == "cmd_vel_nav"  # robot1 is the master
    assert planner2.parameters["cmd_vel_topic"] == "cmd_vel"
    assert all(p.parameters["lockstep"] and p.parameters["robot_poses_topic"] == "/robot_poses"
               and p.parameters["use_sim_time"] for p in (planner1, planner2))
    real = _launch_module().node_specs_for(LAUNCH_ARGS | {"simulator": "false"})
    assert [s.executable for s in real] == ["planner", "planner", "supervisor", "recorder"]
    assert not any(s.parameters["use_sim_time"] or s.parameters.get("robot_poses_topic")
                   for s in real)


@pytest.mark.timeout(60)
def test_sim_hosts_each_node_spec_as_specified(tmp_path) -> None:
    """``sim`` in one process: one node per spec, with the spec's name, namespace and every
    parameter value (the simulator: :func:`simulator_parameters` of its spec)."""
    import rclpy

    from apf_multi.core.scenario import load_scenario
    from apf_multi.nodes.bringup import host
    from apf_multi.nodes.graph import GraphOptions, node_specs, simulator_parameters

    scenario = load_scenario(CASE2)
    options = GraphOptions.from_parameters({"scenario": str(CASE2), "real_time_factor": 0.0,
                                            "bag_dir": str(tmp_path / "bag")})
    rclpy.init(args=[])  # host() makes its nodes on the default context, as sim does
    hosted = []
    try:
        for spec in node_specs(scenario, options):
            node = host(spec, scenario)
            hosted.append(node)
            want = (simulator_parameters(spec, scenario) if spec.executable == "sim"
                    else spec.parameters)
            assert node.get_name() == (spec.name or "simulator")
            assert node.get_namespace() == (spec.namespace or "/")
            for key, value in want.items():
                assert node.get_parameter(key).value == value, (spec.executable, key)
        assert len(hosted) == 5
    finally:
        for node in hosted:
            node.destroy_node()
        rclpy.shutdown()


# -- the simulator publishing a fleet's pose sources ---------------------------------------


@pytest.mark.timeout(120)
@pytest.mark.parametrize("example", ["nav2", "mocap", "diff_drive"])
def test_simulator_publishes_what_a_fleet_would(procs, tmp_path, example) -> None:
    """``sim -p fleet:=FILE`` (the bare simulator): nav2: ``/NAME/amcl_pose``
    (PoseWithCovarianceStamped in ``map``) stamped like each odometry sample; mocap: one
    PoseArray in ``map``, best effort for a tracker's subscribers; diff_drive: TwistStamped
    in, odometry on ``/NAME/diff_drive_controller/odom`` in ``NAME/odom`` starting at
    (0, 0, 0), i.e. relative to the robot's ``odom_origin``."""
    import math

    from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from apf_multi.fleet import load_fleet

    path = REPO / "config" / "fleets" / f"{example}.yaml"
    fleet = load_fleet(path)
    ros = Ros()
    try:
        probe = ros.node("fleet_probe")
        odom: dict[str, list] = {r.name: [] for r in fleet.robots}
        poses: dict[str, list] = {r.name: [] for r in fleet.robots}
        tracked: list = []
        for r in fleet.robots:
            probe.create_subscription(Odometry, r.odom_topic,
                                      lambda m, n=r.name: odom[n].append(m), reliable(100))
            if fleet.pose_source == "localization":
                probe.create_subscription(PoseWithCovarianceStamped, r.pose_topic,
                                          lambda m, n=r.name: poses[n].append(m), reliable(100))
        if fleet.pose_source == "mocap":
            probe.create_subscription(PoseArray, fleet.poses_topic, tracked.append,
                                      QoSProfile(depth=100,
                                                 reliability=ReliabilityPolicy.BEST_EFFORT))
        commands = [probe.create_publisher(TwistStamped if r.stamped else Twist,
                                           r.cmd_vel_topic, reliable()) for r in fleet.robots]
        sim = procs([sys.executable, "-m", "apf_multi.nodes.bringup", *_ros_args(
            fleet=path, planners=False, supervisor=False, record=False, exit_when_done=False,
            cmd_timeout=0.0, real_time_factor=2.0)], dict(os.environ), "sim")
        assert ros.wait(lambda: all(len(v) >= 5 for v in odom.values()), 60), sim.report()
        # this side's writers match the simulator's readers on their own discovery message,
        # which can come after its odometry has: wait for them too
        assert ros.wait(lambda: all(pub.get_subscription_count() > 0 for pub in commands),
                        10), [pub.get_subscription_count() for pub in commands]
        ros.spin_for(0.3)
    finally:
        ros.close()
    for r in fleet.robots:
        first = odom[r.name][0]
        assert first.header.frame_id == r.odom_frame, first.header
        assert first.child_frame_id == r.base_frame, first.child_frame_id
        p = first.pose.pose.position
        if example == "diff_drive":  # each base starts at (0, 0, 0) of its own odom frame
            assert math.hypot(p.x, p.y) < 1e-9, (r.name, p)
        else:
            start = fleet.scenario.starts[fleet.names.index(r.name)]
            assert math.hypot(p.x - start[0], p.y - start[1]) < 1e-9, (r.name, p, start)
        stamps = {_ns(m.header.stamp) for m in odom[r.name]}
        if fleet.pose_source == "localization":
            got = poses[r.name]
            assert got and all(m.header.frame_id == fleet.frame for m in got)
            # stamped like the odometry (the last few may not have their odometry here yet)
            assert len(got) >= 3 and {_ns(m.header.stamp) for m in got[:-3]} <= stamps
        else:
            assert not poses[r.name]
    if fleet.pose_source == "mocap":
        assert tracked and all(m.header.frame_id == fleet.frame
                               and len(m.poses) == len(fleet.robots) for m in tracked)
    assert sim.interrupt(20) == 0, sim.report()


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.mark.timeout(120)
def test_a_slow_twist_answer_and_its_copy_are_one_answer(tmp_path) -> None:
    """A Twist answer that was only slow: the simulator has sent the sample again before the
    answer came, so the planner sends it twice (once per copy of the odometry). Both answer
    that sample; the step waits for the copy, so the copy is not taken for the next
    sample's answer (unstamped, nothing else tells them apart)."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from nodes_util import write_scenario
    from rclpy.parameter import Parameter

    from apf_multi.nodes.simulator import SimulatorNode

    path = write_scenario(tmp_path, "slow", goal=(4.0, 0.0), duration=20.0)
    ros = Ros()
    try:
        planner = ros.node("slow_planner")  # a planner whose first answer is late
        pub = planner.create_publisher(Twist, "/slow/cmd_vel", reliable())
        stamps: list[int] = []
        planner.create_subscription(Odometry, "/slow/odom",
                                    lambda m: stamps.append(_ns(m.header.stamp)), reliable(100))
        sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
            Parameter("scenario", value=str(path)), Parameter("real_time_factor", value=0.0),
            Parameter("startup_timeout", value=10.0), Parameter("lockstep_timeout", value=20.0),
            Parameter("lockstep_resend", value=0.5), Parameter("exit_when_done", value=False)]))

        def answer(v: float) -> None:
            msg = Twist()
            msg.linear.x = v
            pub.publish(msg)

        # sample 0 and, after lockstep_resend without an answer, its copy
        assert ros.wait(lambda: len(stamps) >= 2, timeout=30), stamps
        assert stamps[:2] == [0, 0] and sim.k == 0
        answer(0.1)  # the slow original ...
        answer(0.1)  # ... and the answer to the copy
        assert ros.wait(lambda: any(s > 0 for s in stamps), timeout=10), stamps
        assert sim.k == 1
        ros.spin_for(0.2)
        assert sim.k == 1, "stepped on without an answer to sample 1 (took the copy for it)"
        answer(0.3)
        assert ros.wait(lambda: sim.k >= 2, timeout=10)
        v_cmd = sim.trace().v_cmd[:2, 0].tolist()
    finally:
        ros.close()
    assert sim.lockstep_resends == 1 and sim.lockstep_timeouts == 0
    assert v_cmd == [0.1, 0.3], v_cmd  # the copy's 0.1 would have been sample 1's


def test_lockstep_resends_a_sample_whose_answer_was_lost(tmp_path) -> None:
    """The CI failure of 2026-12-18: the planner answers the first sample before the node
    it publishes to has matched, so the answer is lost and lockstep waited for it until
    lockstep_timeout. Now the simulator publishes the sample again (the odometry to the
    robot it has no answer from), the planner sends the same answer again, and the run
    equals the headless runner's."""
    from geometry_msgs.msg import Twist
    from nodes_util import write_scenario
    from rclpy.parameter import Parameter

    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode

    path = write_scenario(tmp_path, "lossy", goal=(4.0, 2.0), duration=20.0)
    ros = Ros()
    try:
        common = [Parameter("scenario", value=str(path))]
        link = ros.node("lossy_link")  # the supervisor's place: cmd_vel_nav -> cmd_vel
        out = link.create_publisher(Twist, "/lossy/cmd_vel", reliable())
        sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=common + [
            Parameter("real_time_factor", value=0.0), Parameter("startup_timeout", value=10.0),
            Parameter("lockstep_timeout", value=20.0), Parameter("lockstep_resend", value=0.3),
            Parameter("exit_when_done", value=True)]))
        planner = ros.add(PlannerNode(
            namespace="/lossy", context=ros.context, parameter_overrides=common + [
                Parameter("lockstep", value=True),
                Parameter("cmd_vel_topic", value="cmd_vel_nav")]))
        assert ros.wait(lambda: planner.commands_sent >= 1, timeout=30)
        got: list[Twist] = []

        def forward(msg: Twist) -> None:
            got.append(msg)
            out.publish(msg)

        # the link subscribes only now: the first answer went to nobody
        link.create_subscription(Twist, "/lossy/cmd_vel_nav", forward, reliable())
        assert ros.wait(lambda: sim.finished, timeout=60), (sim.k, len(got))
        summary = sim.summary(False).to_dict()
    finally:
        ros.close()
    assert sim.lockstep_timeouts == 0 and sim.lockstep_resends >= 1
    # equal to the headless run: no copy was taken for a later sample's answer
    want = _headless(path)
    for key, value in want.items():
        if key not in ("wall_time", "supervisor"):
            assert summary[key] == value, f"{key}: ROS {summary[key]} vs headless {value}"
