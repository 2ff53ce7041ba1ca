"""Scenario validation: every error names the file, the field and the reason; exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from yaml_edit import mutated

from apf_multi.core.scenario import (
    ScenarioError,
    load_scenario,
    parse_scenario,
    parse_scenario_text,
)

REPO = Path(__file__).resolve().parents[2]
CASE2 = REPO / "config" / "case2.yaml"


def case2_data() -> dict:
    return yaml.safe_load(CASE2.read_text())


def mutate(path: list, value, delete: bool = False) -> dict:
    return mutated(case2_data(), path, value, delete)


BAD = {
    "negative gain": (mutate(["gains", "eta_obstacle"], -1.0), "gains.eta_obstacle", "positive"),
    "zero influence": (mutate(["gains", "rho0_robot"], 0), "gains.rho0_robot", "positive"),
    "start inside obstacle": (mutate(["robots", 0, "start"], [30.0, 30.0, 0.0]),
                              "robots[0].start", "inside obstacle"),
    "two masters": (mutate(["robots", 1, "master"], True), "robots[1].master", "only one master"),
    "missing goal": (mutate(["robots", 1, "goal"], None, delete=True), "robots[1].goal",
                     "required"),
    "unknown key": (mutate(["gains", "k_rep"], 1.0), "gains.k_rep", "unknown key"),
    "unknown top key": (mutate(["speed"], 3), "speed", "unknown key"),
    "not a number": (mutate(["step"], "fast"), "step", "must be a number"),
    "infinite": (mutate(["duration"], float("inf")), "duration", "finite"),
    "bool as number": (mutate(["gains", "k_att"], True), "gains.k_att", "must be a number"),
    "huge": (mutate(["robots", 0, "goal"], [1e300, 0.0]), "robots[0].goal[0]", "at most"),
    "bad name": (mutate(["robots", 0, "name"], "robot 1"), "robots[0].name", "ROS name"),
    "duplicate name": (mutate(["robots", 1, "name"], "robot1"), "robots[1].name", "duplicate"),
    "v_min above v_max": (mutate(["supervisor", "v_min"], 5.0), "supervisor.v_min", "below"),
    "no master": (mutate(["robots", 0, "master"], False), "supervisor.enabled", "master"),
    "non-convex": (mutate(["obstacles"], [{"polygon": [[0, 0], [4, 0], [1, 1], [0, 4]]}]),
                   "obstacles[0].polygon", "convex"),
    "overlapping robots": (mutate(["robots", 1, "start"], [1.5, 10.0, 0.0]), "robots[1].start",
                           "overlaps"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_each_validation_error_names_field_and_reason(case):
    data, field, reason = BAD[case]
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "bad.yaml")
    assert err.value.source == "bad.yaml"
    assert err.value.field == field
    assert reason in err.value.reason
    assert str(err.value).startswith(f"bad.yaml: {field}: ")


def test_yaml_tags_that_construct_objects_are_refused(tmp_path):
    path = tmp_path / "evil.yaml"
    path.write_text("name: !!python/object/apply:os.system ['echo hi']\nrobots: []\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert "not valid YAML" in err.value.reason


@pytest.mark.parametrize("case", ["two masters", "missing goal", "unknown key"])
def test_cli_exits_2_without_traceback(case, tmp_path):
    data, field, _ = BAD[case]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    proc = subprocess.run([sys.executable, "-m", "apf_multi.cli", "run", str(path), "--json"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(path) in proc.stderr and field in proc.stderr
    assert proc.stdout == ""


def test_missing_file_is_a_clear_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "apf_multi.cli", "run",
                           str(tmp_path / "nope.yaml")], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "does not exist" in proc.stderr


def test_walls_boxes_and_defaults():
    s = load_scenario(CASE2)
    assert s.names == ["robot1", "robot2"] and s.master_index == 0
    assert s.obstacles.n_polygons == 2 and s.obstacle_specs[0]["wall"]["thickness"] == 1.0
    assert s.robots[1].v_max == 2.0 and s.supervisor.enabled


def test_a_scenario_without_master_loads_when_the_supervisor_is_off():
    s = parse_scenario({"robots": [{"name": "a", "start": [0, 0, 0], "goal": [4, 0]}]})
    assert s.master_index is None and not s.supervisor.enabled


@pytest.mark.parametrize(("text", "field", "reason"), [
    ("step: 0.1\nstep: 0.2\n", "line 4", "duplicate key"),
    ("step: 1.0e-300\n", "step", "at most"),
    ("duration: 1.0e308\n", "duration", "at most"),
])
def test_hostile_numbers_and_duplicate_keys(text, field, reason):
    base = "robots:\n  - {name: a, start: [0, 0, 0], goal: [4, 0]}\n"
    with pytest.raises(ScenarioError) as err:
        parse_scenario_text(base + text, "h.yaml")
    assert err.value.field == field and reason in err.value.reason


def test_unsigned_exponents_are_numbers():
    s = parse_scenario_text("duration: 1e2\nrobots:\n  - {name: a, start: [0, 0], goal: [4, 0]}\n")
    assert s.duration == 100.0


def test_every_yaml_block_in_readme_is_a_valid_scenario_or_fleet_file():
    """README's YAML examples are files a user copies: each must load (a fleet file when it
    has a fleet: section, else a scenario), so none can go stale unnoticed."""
    import re

    from apf_multi.fleet.fleetfile import parse_fleet_text

    blocks = re.findall(r"```yaml\n(.*?)```", (REPO / "README.md").read_text("utf-8"), re.S)
    assert len(blocks) >= 2, "README's scenario and fleet examples not found"
    for i, text in enumerate(blocks):
        data = yaml.safe_load(text)
        source = f"README.md yaml block {i + 1}"
        if isinstance(data, dict) and "fleet" in data:
            parse_fleet_text(text, source)
        else:
            parse_scenario_text(text, source)
