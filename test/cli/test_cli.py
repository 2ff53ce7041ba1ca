"""apf_multi.cli: the command line is a layer; the library takes typed arguments."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from apf_multi.cli import main
from apf_multi.nodes.replay import ReplayOptions

PACKAGE = Path(__file__).resolve().parents[2] / "apf_multi"


def test_replay_arguments_parsed_once_and_passed_typed(monkeypatch) -> None:
    seen: list[tuple[ReplayOptions, list[str]]] = []

    def fake(options: ReplayOptions, ros_args: list[str]) -> int:
        seen.append((options, list(ros_args)))
        return 0

    monkeypatch.setattr("apf_multi.nodes.replay.replay_bag", fake)
    argv = ["replay", "b", "--rate", "2", "--wait-for", "/a", "--wait-for", "/b", "--quiet",
            "--wait-timeout", "3", "--ros-args", "-r", "__ns:=/x"]
    assert main(argv) == 0
    assert seen == [(ReplayOptions("b", 2.0, ("/a", "/b"), 3.0, True),
                     ["--ros-args", "-r", "__ns:=/x"])]


def test_other_commands_refuse_unknown_arguments(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "x.yaml", "--ros-args"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    # said by the sub-command, with its usage (not the top level's list of commands)
    assert "apf-multi run: error: unrecognized arguments: --ros-args" in err, err
    assert err.startswith("usage: apf-multi run "), err


@pytest.mark.parametrize("folder", ["bag", "wire"])
def test_the_library_never_imports_the_cli_nor_argparse(folder: str) -> None:
    """No import cycle, no Namespace in the library: bag/, wire/ and core/ import neither
    apf_multi.cli nor argparse, and never print."""
    offenders = []
    for path in sorted((PACKAGE / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "argparse" or n.startswith("apf_multi.cli") for n in names):
                offenders.append(f"{path.relative_to(PACKAGE)}: {names}")
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "print":
                offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: print")
    assert offenders == []


def test_run_says_each_load_time_warning_once_on_stderr(tmp_path, capsys) -> None:
    """`apf-multi run` of a scenario that cannot succeed (two robots sharing a goal) names
    both robots in one warning line on stderr and still runs."""
    from apf_multi.cli import main

    path = tmp_path / "shared.yaml"
    path.write_text("defaults: {radius: 0.2, v_max: 0.5, a_max: 1.0}\nduration: 5\n"
                    "robots:\n  - {name: a, start: [1, 1], goal: [5, 5]}\n"
                    "  - {name: b, start: [2, 1], goal: [5.1, 5]}\n")
    assert main(["run", str(path)]) == 0
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.startswith("apf-multi: warning:")]
    assert lines and len(set(lines)) == len(lines)  # each said once
    assert all(str(path) in line for line in lines)
    assert any("'a' and 'b'" in line and "cannot both arrive" in line for line in lines)
    assert "scenario shared" in out


def test_the_text_summary_names_each_deadlock() -> None:
    import io

    from apf_multi.cli.output import print_summary

    robot = {"master": False, "reached": False, "time_to_goal": None, "path_length": 1.0,
             "final_distance_to_goal": 2.0, "min_obstacle_clearance": None,
             "stuck_intervals": [[3.0, 9.0]]}
    summary = {"scenario": "s", "supervisor": False, "sim_time": 9.0, "wall_time": 0.1,
               "collisions": 0, "min_separation": 1.0, "local_minimum": True, "boosts": 0,
               "deadlocks": [{"robots": ["a", "b"], "start": 3.0, "end": 9.0}],
               "robots": {"a": robot, "b": robot}}
    out = io.StringIO()
    print_summary(summary, out)
    assert "deadlock: a, b stuck together 3.0-9.0 s" in out.getvalue()


def test_only_the_command_run_is_built_and_help_lists_every_one() -> None:
    """`apf-multi analyze ...` imports no other sub-command's modules (replay's parser
    needs the ROS replay node's module), and the parser built for one command lists and
    refuses the same as the parser with every command built."""
    import subprocess
    import sys

    from apf_multi.cli import COMMANDS, build_parser

    code = ("import sys\nfrom apf_multi.cli import main\n"
            "assert main(['analyze', '/nonexistent/bag']) == 2\n"
            "print(sorted(m for m in sys.modules if m.startswith('apf_multi.cli.')"
            " or m == 'apf_multi.nodes.replay'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.split() == ["['apf_multi.cli.analyze',", "'apf_multi.cli.output']"]
    full = build_parser()
    assert build_parser(["analyze", "x"]).format_help() == full.format_help()
    for name in COMMANDS:
        assert build_parser([name]).format_help() == full.format_help()
        assert name in full.format_help()


def test_analyze_imports_numpy_without_huge_pages_and_leaves_the_environment() -> None:
    """`apf-multi analyze` turns numpy's transparent-huge-page advice off for its process
    (numpy's NUMPY_MADVISE_HUGEPAGE, read at import), and only for it: the variable is not
    left in the environment; a value the user set is kept."""
    import os
    import subprocess
    import sys

    code = ("import os, sys\nfrom apf_multi.cli import main\n"
            "assert main(['analyze', '/nonexistent/bag']) == 2\n"
            "import numpy\n"
            "print(numpy._core.multiarray._get_madvise_hugepage(),"
            " os.environ.get('NUMPY_MADVISE_HUGEPAGE'))\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env).stdout.split()
    assert out == ["False", "None"]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**env, "NUMPY_MADVISE_HUGEPAGE": "1"}).stdout.split()
    assert out == ["True", "1"]


@pytest.mark.parametrize("fleet", ["diff_drive", "nav2"])
def test_run_takes_a_fleet_file_and_runs_its_scenario(fleet: str, capsys) -> None:
    """A fleet file is a scenario plus a fleet: section (README): `apf-multi run` runs its
    scenario headless, the summary equal to the library's run of ``load_fleet(...).scenario``."""
    import json

    from apf_multi.core.runner import run
    from apf_multi.fleet import load_fleet

    path = PACKAGE.parent / "config" / "fleets" / f"{fleet}.yaml"
    assert main(["run", str(path), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    want = run(load_fleet(path).scenario).summary().to_dict()
    got.pop("wall_time"), want.pop("wall_time")
    assert got == want and got["scenario"] == fleet
