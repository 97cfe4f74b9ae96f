#!/usr/bin/env bash
# Create/refresh the project virtualenv in <repo>/.venv and install circhyd_ros into it.
# Idempotent: the venv is only (re)created when missing or broken, requirements.txt is only
# re-installed when it changed, and the package itself is always re-installed (non-editable,
# so its share/ data files land under .venv/share for ament_index_python).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
VENV="$REPO/.venv"
PY="${PYTHON:-python3}"
STAMP="$VENV/.circhyd_requirements.sha256"
PIP_QUIET=(-qq --disable-pip-version-check --no-input)  # -qq: errors only

log() { printf 'setup.sh: %s\n' "$*" >&2; }
trap 'log "FAILED (line $LINENO): $BASH_COMMAND"' ERR

venv_ok() {
    [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c 'import sys, pip; sys.exit(sys.prefix == sys.base_prefix)' >/dev/null 2>&1
}

if ! venv_ok; then
    if [ -e "$VENV" ]; then
        log "removing broken virtualenv $VENV"
        rm -rf "$VENV"
    fi
    log "creating virtualenv $VENV with $("$PY" --version 2>&1)"
    "$PY" -m venv "$VENV"
fi
VPY="$VENV/bin/python"

req_hash="$(cd "$REPO" && "$VPY" -c 'import hashlib, sys; print(hashlib.sha256(open("requirements.txt", "rb").read() + sys.version.encode()).hexdigest())')"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$req_hash" ]; then
    log "installing requirements.txt"
    rm -f "$STAMP"
    "$VPY" -m pip install "${PIP_QUIET[@]}" -r "$REPO/requirements.txt"
    printf '%s\n' "$req_hash" > "$STAMP"
fi

# Build from a clean copy so stale build/ or *.egg-info never leak into the install.
src="$(mktemp -d "${TMPDIR:-/tmp}/circhyd_setup.XXXXXX")"
trap 'rm -rf "$src"' EXIT
for item in package.xml setup.py setup.cfg resource config launch circhyd_ros; do
    if [ -e "$REPO/$item" ]; then
        cp -R "$REPO/$item" "$src/"
    fi
done
mkdir -p "$src/config"
find "$src" -name __pycache__ -prune -exec rm -rf {} +
log "installing circhyd_ros into $VENV"
"$VPY" -m pip install "${PIP_QUIET[@]}" --no-deps --force-reinstall --no-build-isolation "$src"

AMENT_PREFIX_PATH="$VENV" "$VPY" -c '
from ament_index_python.packages import get_package_share_directory
import os
share = get_package_share_directory("circhyd_ros")
assert os.path.isfile(os.path.join(share, "package.xml")), share
' || { log "circhyd_ros is not visible to ament_index_python under $VENV"; exit 1; }
log "ok ($VENV)"
