#!/usr/bin/env bash
# Lint + tests: `bash scripts/test.sh [pytest args...]` (e.g. -k colcon, -x).
# Sets up the environment first (scripts/env.sh: venv, deps, LOCALHOST discovery, own
# ROS_DOMAIN_ID). Per-test timeout: APF_TEST_TIMEOUT seconds (default 120).
# One run, whose result counts: nothing is retried. Tests that SIGKILL DDS peers of nodes
# they host run in a pytest process of their own (@pytest.mark.isolated, test/conftest.py),
# so a native crash there fails that test, with its output, and the run goes on.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/env.sh
source "$root/scripts/env.sh"
cd "$root"
# env.sh has made rclpy importable: a test marked `ros` fails, never skips, if it is not
export APF_TEST_REQUIRE_ROS="${APF_TEST_REQUIRE_ROS:-1}"

echo "== ruff check ($(ruff --version))"
ruff check .

echo "== mypy --strict ($(mypy --version)): the typed packages (settings in pyproject.toml)"
mypy apf_multi/core apf_multi/bag apf_multi/wire apf_multi/sweep apf_multi/fleet

echo "== pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE)"
rc=0
python -X faulthandler -m pytest -q --timeout="${APF_TEST_TIMEOUT:-120}" test/ "$@" || rc=$?
if [ "$rc" -gt 128 ]; then
    echo "test.sh: FAILED: pytest itself died by signal $((rc - 128)) (a crash in native code; its Python stacks are above)" >&2
    exit "$rc"
fi
if [ "$rc" -eq 5 ]; then
    echo "test.sh: FAILED: pytest collected no tests (exit code 5)" >&2
    exit 1
fi
if [ "$rc" -ne 0 ]; then
    echo "test.sh: FAILED: pytest exit code $rc" >&2
fi
exit "$rc"
