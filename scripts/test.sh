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

echo "== pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE)"
rc=0
python -m pytest -q --timeout="${APF_TEST_TIMEOUT:-120}" test/ "$@" || rc=$?
if [ "$rc" -eq 5 ]; then
    echo "test.sh: FAILED: pytest collected no tests (exit code 5)" >&2
    exit 1
fi
if [ "$rc" -ne 0 ]; then
    echo "test.sh: FAILED: pytest exit code $rc" >&2
fi
exit "$rc"
