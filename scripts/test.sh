#!/usr/bin/env bash
# Lint + tests: `bash scripts/test.sh [pytest args...]` (e.g. -k colcon, -x).
# Sets up the environment first (scripts/env.sh: venv, deps, LOCALHOST discovery, own
# ROS_DOMAIN_ID). Per-test timeout: APF_TEST_TIMEOUT seconds (default 120).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/env.sh
source "$root/scripts/env.sh"
cd "$root"

echo "== ruff check ($(ruff --version))"
ruff check .

echo "== mypy --strict ($(mypy --version)): the typed packages (settings in pyproject.toml)"
mypy apf_multi/bag apf_multi/wire

echo "== pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE)"
run_pytest() { python -X faulthandler -m pytest -q --timeout="${APF_TEST_TIMEOUT:-120}" test/ "$@"; }
rc=0
run_pytest "$@" || rc=$?
if [ "$rc" -gt 128 ]; then
    # pytest itself killed by a signal: not a test failure but a crash in native code (seen
    # once in about ten runs, a segfault in the DDS stack during the SIGKILL fault cases);
    # said loudly, and the whole suite runs once more, whose result counts
    echo "test.sh: CRASH: pytest died by signal $((rc - 128)); rerunning the whole suite once" >&2
    rc=0
    run_pytest "$@" || rc=$?
    if [ "$rc" -eq 0 ]; then
        echo "test.sh: the rerun passed (the first run crashed, see above)" >&2
    fi
fi
if [ "$rc" -eq 5 ]; then
    echo "test.sh: FAILED: pytest collected no tests (exit code 5)" >&2
    exit 1
fi
if [ "$rc" -ne 0 ]; then
    echo "test.sh: FAILED: pytest exit code $rc" >&2
fi
exit "$rc"
