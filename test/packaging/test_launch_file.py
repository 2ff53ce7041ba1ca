"""launch/apf_multi.launch.py, run the way ``ros2 launch`` runs it, over real DDS.

There is no ``launch`` / ``launch_ros`` wheel on PyPI, so this test stands in for them: tiny
stand-ins for the five launch classes the file uses record what it asks for, the
OpaqueFunction is called with the launch arguments, and every ``Node`` action is started as
launch_ros starts one: ``<prefix>/lib/apf_multi/EXE --ros-args -r __node:=NAME -r __ns:=/NS
--params-file FILE`` with the parameters in a ``/**: ros__parameters:`` file. What it checks
is the file's content (arguments, nodes, parameters and their wiring), not the launch
library: case 2 in lockstep through separate processes, recorded, both robots arrive.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
import yaml
from nodes_util import REPO, reliable

pytestmark = pytest.mark.ros

LAUNCH_FILE = "apf_multi.launch.py"


class _Action:
    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict[str, str]) -> str:
        return context[self.name]


def _stand_ins(monkeypatch) -> None:
    """``launch``, ``launch.actions``, ``launch.substitutions``, ``launch_ros.actions``."""
    launch = types.ModuleType("launch")
    launch.LaunchDescription = lambda entities: list(entities)
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = type("DeclareLaunchArgument", (_Action,), {})
    actions.OpaqueFunction = type("OpaqueFunction", (_Action,), {})
    substitutions = types.ModuleType("launch.substitutions")
    substitutions.LaunchConfiguration = _Configuration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = type("Node", (_Action,), {})
    for name, module in (("launch", launch), ("launch.actions", actions),
                         ("launch.substitutions", substitutions), ("launch_ros", launch_ros),
                         ("launch_ros.actions", ros_actions)):
        monkeypatch.setitem(sys.modules, name, module)


def _load(path: Path):
    spec = importlib.util.spec_from_file_location("apf_multi_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _command(prefix, node, tmp_path: Path, i: int) -> list[str]:
    kw = node.kwargs
    exe = prefix.prefix / "lib" / kw["package"] / kw["executable"]
    cmd = [str(exe), "--ros-args"]
    if kw.get("name"):
        cmd += ["-r", f"__node:={kw['name']}"]
    if kw.get("namespace"):
        cmd += ["-r", f"__ns:=/{kw['namespace'].lstrip('/')}"]
    for j, params in enumerate(kw.get("parameters", [])):
        file = tmp_path / f"params_{i}_{j}.yaml"
        file.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}), encoding="utf-8")
        cmd += ["--params-file", str(file)]
    return cmd


@pytest.mark.timeout(240)
def test_launch_file_runs_case2_as_separate_processes(colcon_prefix, procs, ros, tmp_path,
                                                      monkeypatch) -> None:
    from nav_msgs.msg import Odometry

    from apf_multi.bag.analysis import analyze_bag
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import load_scenario

    _stand_ins(monkeypatch)
    monkeypatch.setenv("AMENT_PREFIX_PATH", colcon_prefix.env["AMENT_PREFIX_PATH"])
    installed = colcon_prefix.prefix / "share" / "apf_multi" / "launch" / LAUNCH_FILE
    entities = _load(installed).generate_launch_description()
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities
                if type(e).__name__ == "DeclareLaunchArgument"}
    assert Path(declared["scenario"]).name == "case2.yaml", declared
    assert Path(declared["scenario"]).is_file()
    opaque = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    assert len(opaque) == 1
    case2 = REPO / "config" / "case2.yaml"
    # lockstep, and a lockstep wait long enough for five processes starting on a loaded
    # machine: past it the simulator steps without a late planner, and the run is no longer
    # the headless one (the comparison below)
    context = declared | {"scenario": str(case2), "real_time_factor": "0.0",
                          "lockstep_timeout": "30.0"}
    nodes = opaque[0].kwargs["function"](context)
    kinds = sorted(n.kwargs["executable"] for n in nodes)
    assert kinds == ["planner", "planner", "recorder", "sim", "supervisor"], kinds

    env = dict(colcon_prefix.env)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        env[key] = os.environ[key]
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    # the recorder last and late (as a slow process may come up): the simulator must wait
    # for it (startup_wait_for), or the bag misses the first samples
    order = sorted(range(len(nodes)), key=lambda i: nodes[i].kwargs["executable"] == "recorder")
    started = []
    for i in order:
        if nodes[i].kwargs["executable"] == "recorder":
            time.sleep(3.0)
        started.append(procs(_command(colcon_prefix, nodes[i], tmp_path, i), env,
                             f"{nodes[i].kwargs['executable']}_{i}", cwd=tmp_path))

    scenario = load_scenario(case2)
    position = np.full((len(scenario.names), 2), np.nan)
    watch = ros.node("launch_watch")
    for i, name in enumerate(scenario.names):
        watch.create_subscription(Odometry, f"/{name}/odom", lambda m, i=i: position.__setitem__(
            i, (m.pose.pose.position.x, m.pose.pose.position.y)), reliable(50))
    tol = scenario.control.goal_tolerance
    arrived = ros.wait(lambda: bool(np.all(np.linalg.norm(position - scenario.goals, axis=1)
                                           <= tol)), timeout=180)
    assert arrived, (position, "\n".join(p.report() for p in started))
    ros.spin_for(1.0)  # the last samples reach the recorder
    for p in started:  # Ctrl-C, as on `ros2 launch`
        os.killpg(p.popen.pid, signal.SIGINT)
    codes = [p.wait(20) for p in started]
    assert codes == [0] * len(started), "\n".join(p.report() for p in started)

    bags = list((tmp_path / "bags").glob("case2_*"))
    assert len(bags) == 1, list(tmp_path.iterdir())
    # the recorder is a process of its own; the simulator waited for it (startup_wait_for),
    # so the bag starts at sample 0
    assert _first_odometry_stamps(bags[0]) == {f"/{n}/odom": 0 for n in scenario.names}
    _, got = analyze_bag(bags[0], progress=False)
    want = run(scenario).trace
    step = scenario.step
    for i, name in enumerate(scenario.names):
        robot = got["robots"][name]
        reached_at = want.t[np.flatnonzero(np.linalg.norm(
            want.pose[:, i, :2] - scenario.goals[i], axis=1) <= tol)[0]]
        assert robot["reached"], got["robots"]
        assert abs(robot["time_to_goal"] - reached_at) <= 2 * step + 1e-9, (name, robot)
    assert got["collisions"] == 0 and got["boosts"] > 0, got


def _first_odometry_stamps(bag: Path) -> dict[str, int]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    first: dict[str, int] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        odom = [c for c in reader.connections if c.topic.endswith("/odom")]
        for conn, _, raw in reader.messages(connections=odom):
            stamp = reader.deserialize(raw, conn.msgtype).header.stamp
            ns = stamp.sec * 1_000_000_000 + stamp.nanosec
            first[conn.topic] = min(first.get(conn.topic, ns), ns)
    return first


def test_launch_file_gives_planner_strategies_to_the_planners(tmp_path, monkeypatch) -> None:
    """A vortex_follow scenario: every planner gets ``strategy: vortex_follow``, the master's
    publishes ``cmd_vel`` itself and no supervisor node is started (a params file would
    silently carry a misspelt name, so the names are checked against the planner's)."""
    from apf_multi.core.families import generate, to_yaml
    from apf_multi.nodes.planner import head_params, planner_params

    _stand_ins(monkeypatch)
    path = tmp_path / "corridor.yaml"
    path.write_text(to_yaml(generate("corridor", None, 0, "vortex_follow")), encoding="utf-8")
    module = _load(REPO / "launch" / LAUNCH_FILE)
    context = {"scenario": str(path), "real_time_factor": "0.0", "supervisor": "true",
               "record": "false", "cmd_vel_stamped": "false", "simulator": "true",
               "control_rate": "20.0", "lockstep_timeout": "2.0"}
    nodes = module._nodes(context)
    planners = [n for n in nodes if n.kwargs["executable"] == "planner"]
    assert sorted(n.kwargs["executable"] for n in nodes) == ["planner", "planner", "sim"]
    declared = {p.name for p in [*head_params("robot1"), *planner_params(None, "robot1")]} | {
        "use_sim_time"}
    for node in planners:
        params = node.kwargs["parameters"][0]
        assert params["strategy"] == "vortex_follow" and params["cmd_vel_topic"] == "cmd_vel"
        assert set(params) <= declared, set(params) - declared
