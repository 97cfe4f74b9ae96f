#!/usr/bin/env bash
# Run a command inside the project environment:
#   ./tools/env.sh run_experiment --help
#   ./tools/env.sh python -m pytest -q
# Can also be sourced (`source tools/env.sh`) to set the variables in the current shell.
_circhyd_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
export AMENT_PREFIX_PATH="$_circhyd_repo/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$_circhyd_repo/.venv/bin:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
unset _circhyd_repo

if [ "${BASH_SOURCE[0]}" != "$0" ]; then
    return 0   # sourced
fi
if [ "$#" -eq 0 ]; then
    echo "usage: $0 COMMAND [ARGS...]   (run ./tools/setup.sh first)" >&2
    exit 2
fi
exec "$@"
