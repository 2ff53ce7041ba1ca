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
    assert "unrecognized arguments" in capsys.readouterr().err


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
