"""Bad files and parameters: malformed and hostile scenario YAML (object-constructing tags,
wrong types, missing keys, huge numbers) and out-of-range parameters at start-up and at run
time; each refusal names the field."""

from __future__ import annotations

import math

import pytest
from faults_util import LogWatch, child_env, module_cmd, ros_args

R = "robots:\n  - {name: a, start: [0, 0, 0], goal: [1, 1]}\n"
HEAD = "name: h\nstep: 0.05\n"


def _laughs(levels: int) -> str:
    """``&lN [&lN-1 [...], *lN-1, ... (8 times)]``: 9**levels leaves in a few hundred bytes."""
    if levels == 1:
        return "&l1 [" + ", ".join(["x"] * 9) + "]"
    return f"&l{levels} [{_laughs(levels - 1)}, " + ", ".join([f"*l{levels - 1}"] * 8) + "]"


YAML_CASES = [  # (id, text, the field the refusal names, what its reason must say)
    # {pwned}: a file in the test's tmp_path, which the test checks was not created
    ("python_object_apply", "!!python/object/apply:os.system ['touch {pwned}']\n", "line 1",
     "python/object/apply"),
    ("python_object_new", "name: h\nstep: !!python/object/new:float [0.05]\n" + R, "line 2",
     "python/object/new"),
    ("python_name", HEAD + "gains: {k_att: !!python/name:os.system }\n" + R, "line 3",
     "python/name"),
    ("binary", "name: !!binary aGVsbG8=\nstep: 0.05\n" + R, "name", "non-empty string"),
    ("malformed", "name: [unclosed\n", "line 2", "not valid YAML"),
    ("not_a_mapping", "- 1\n- 2\n", "", "must be a mapping"),
    ("duplicate_key", HEAD + "step: 0.1\n" + R, "line 3", "duplicate key 'step'"),
    ("missing_robots", HEAD, "robots", "non-empty list"),
    ("wrong_type_step", "name: h\nstep: fast\n" + R, "step", "number"),
    ("bool_step", "name: h\nstep: true\n" + R, "step", "number"),
    ("negative_step", "name: h\nstep: -0.05\n" + R, "step", "positive"),
    ("huge_duration", HEAD + "duration: 1.0e+300\n" + R, "duration", "at most"),
    ("inf_duration", HEAD + "duration: 1.0e+400\n" + R, "duration", "finite"),
    ("huge_int", HEAD + "duration: " + "9" * 60 + "\n" + R, "duration", "at most"),
    ("huge_radius", HEAD + "robots:\n  - {name: a, start: [0, 0, 0], goal: [1, 1], "
     "radius: 1.0e+308}\n", "robots[0].radius", "at most"),
    ("huge_goal", HEAD + "robots:\n  - {name: a, start: [0, 0, 0], goal: [1.0e+308, 1]}\n",
     "robots[0].goal[0]", "at most"),
    ("nan_start", HEAD + "robots:\n  - {name: a, start: [.nan, 0, 0], goal: [1, 1]}\n",
     "robots[0].start[0]", "finite"),
    ("huge_gain", HEAD + "gains: {k_att: 1.0e+308}\n" + R, "gains.k_att", "at most"),
    ("bad_name", HEAD + "robots:\n  - {name: 'a/b c', start: [0, 0, 0], goal: [1, 1]}\n",
     "robots[0].name", "ROS name"),
    ("duplicate_robot", HEAD + "robots:\n  - {name: a, start: [0, 0, 0], goal: [1, 1]}\n"
     "  - {name: a, start: [5, 0, 0], goal: [1, 1]}\n", "robots[1].name", "duplicate"),
    ("unknown_key", HEAD + "gainz: {}\n" + R, "gainz", "unknown key"),
    # the first obstacle nests nine levels of aliases, 9**9 leaves if anything expanded or
    # walked them: refused at that entry instead
    ("billion_laughs", HEAD + R + "obstacles:\n  - " + _laughs(9) + "\n", "obstacles[0]",
     "must be a mapping"),
]


@pytest.mark.parametrize("case,text,field,reason", YAML_CASES,
                         ids=[c[0] for c in YAML_CASES])
def test_hostile_scenario_yaml_is_refused_naming_the_field(tmp_path, case, text, field, reason,
                                                           faults) -> None:
    from apf_multi.core.scenario import ScenarioError, load_scenario
    from apf_multi.errors import UsageError

    pwned = tmp_path / "apf_pwned"
    path = tmp_path / f"{case}.yaml"
    path.write_text(text.replace("{pwned}", str(pwned)), encoding="utf-8")
    faults.inject()
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert not pwned.exists(), "the scenario file ran a command"
    assert isinstance(info.value, UsageError)
    # the field as the error states it (a substring of the whole message could match the path)
    assert (info.value.source, info.value.field) == (str(path), field), str(info.value)
    assert reason in info.value.reason and str(info.value) == f"{path}: {field}: " \
        f"{info.value.reason}", str(info.value)
    faults.survive()


def _p(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


START_CASES = [  # node, parameter, value
    ("planner", "control_rate", -5.0), ("planner", "k_att", math.nan),
    ("planner", "v_max", 1e308), ("planner", "odom_timeout", math.inf),
    ("planner", "goal_x", 1e308), ("planner", "v_max", "fast"), ("planner", "robot", "a/b"),
    ("planner", "odom_reliability", "sometimes"), ("simulator", "real_time_factor", -1.0),
    ("simulator", "cmd_timeout", 1e308), ("simulator", "lockstep_timeout", 0.0),
    ("supervisor", "v_min", 0.0), ("supervisor", "stuck_speed_fraction", 2.0),
    ("supervisor", "status_rate", math.nan),
]


@pytest.mark.ros
@pytest.mark.parametrize("node,name,value", START_CASES,
                         ids=[f"{n}-{p}-{v}" for n, p, v in START_CASES])
def test_out_of_range_parameter_at_start_is_refused(ros, tmp_path, node, name, value,
                                                    faults) -> None:
    from nodes_util import write_scenario

    from apf_multi.errors import UsageError
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode
    from apf_multi.nodes.supervisor import SupervisorNode

    cls = {"planner": PlannerNode, "simulator": SimulatorNode, "supervisor": SupervisorNode}
    path = write_scenario(tmp_path, "pa")
    kwargs = {"namespace": "/pa"} if node == "planner" else {}
    faults.inject()
    with pytest.raises(UsageError) as info:
        ros.add(cls[node](context=ros.context, parameter_overrides=[
            _p("scenario", str(path)), _p(name, value)], **kwargs))
    assert name in str(info.value), str(info.value)
    faults.survive()


RUNTIME_CASES = [("v_max", -1.0), ("v_max", math.nan), ("k_att", math.inf),
                 ("goal_x", 1e308), ("odom_timeout", -0.1), ("rho0_robot", 0.0),
                 ("control_rate", 50.0), ("robots", ["x"]), ("v_max", "fast")]


@pytest.mark.ros
def test_out_of_range_parameters_at_run_time_are_refused(ros, faults) -> None:
    """``ros2 param set`` semantics: refused with a reason naming the field, value kept."""
    from rclpy.parameter import Parameter

    from apf_multi.nodes.planner import PlannerNode

    pl = ros.add(PlannerNode(namespace="/prt", context=ros.context, parameter_overrides=[
        _p("goal_x", 1.0), _p("goal_y", 1.0)]))
    logs = LogWatch(ros.node("prt_logs"), {pl.get_logger().name})
    for name, value in RUNTIME_CASES:
        before = pl.get_parameter_or(name).value
        faults.inject()
        try:
            result = pl.set_parameters([Parameter(name, value=value)])[0]
            ok, reason = result.successful, result.reason
        except Exception as exc:  # rclpy refuses a wrong type by raising
            ok, reason = False, str(exc)
        assert not ok, f"{name} := {value!r} accepted"
        # rclpy's own type check answers before the node's callbacks and does not say the
        # name; the node logs a line that does
        if isinstance(value, str) and isinstance(before, float):
            assert "Wrong parameter type" in reason, (name, reason)
            assert ros.wait(lambda name=name: logs.matching(f"parameter {name}: refused"),
                            timeout=5), (name, logs.lines)
        else:
            assert name in reason, (name, reason)
        assert pl.get_parameter_or(name).value == before
        faults.survive()
    assert math.isfinite(pl.limits.v_max[0]) and pl.limits.v_max[0] > 0
    assert pl.set_parameters([Parameter("v_max", value=0.7)])[0].successful
    assert pl.limits.v_max[0] == 0.7


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_executables_refuse_bad_params_and_files_with_exit_2(procs, tmp_path, faults) -> None:
    """A hostile scenario file, a --params-file with a huge number and a bad -p: exit 2,
    one line naming the field, no traceback."""
    pwned = tmp_path / "apf_pwned"
    bad_yaml = tmp_path / "evil.yaml"
    bad_yaml.write_text(f"!!python/object/apply:os.system ['touch {pwned}']\n")
    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    control_rate: 1.0e+300\n")
    runs = [
        ("sim", module_cmd("bringup", *ros_args(scenario=bad_yaml)), "python/object"),
        ("planner_file", module_cmd("planner", "--ros-args", "-r", "__ns:=/pe",
                                    "--params-file", str(params)), "control_rate"),
        ("supervisor", module_cmd("supervisor", *ros_args(v_min=-1.0)), "v_min"),
        ("planner_type", module_cmd("planner", *ros_args("/pt", v_max="fast")), "v_max"),
    ]
    started = [(name, procs(cmd, child_env(), name), field) for name, cmd, field in runs]
    faults.inject(len(started))
    codes = [proc.wait(40) for _name, proc, _field in started]
    assert not pwned.exists(), "the scenario file ran a command"
    for (_name, proc, field), rc in zip(started, codes, strict=True):
        assert rc == 2, proc.report()
        assert field in proc.stderr and "Traceback" not in proc.stderr, proc.report()
        faults.survive()
