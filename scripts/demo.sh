#!/usr/bin/env bash
# Demo: `bash scripts/demo.sh [args...]` runs the case-2 scenario (config/case2.yaml).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/env.sh
source "$root/scripts/env.sh"
cd "$root"

# TODO(demo owner): run `sim` ros2-run-style, found through the ament index, e.g.
#   apf_colcon_build >/dev/null          # from env.sh: colcon build + source install/setup.bash
#   prefix="$(python -c "from ament_index_python.packages import get_package_prefix as g; print(g('apf_multi'))")"
#   share="$(python -c "from ament_index_python.packages import get_package_share_directory as g; print(g('apf_multi'))")"
#   exec "$prefix/lib/apf_multi/sim" --config "$share/config/case2.yaml" "$@"
# Until then, the CLI entry point:
exec python -m apf_multi.cli demo "$@"
