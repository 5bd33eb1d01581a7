#!/usr/bin/env bash
# Installs the MuJoCo library visforce's `mujoco` feature links (issue 10): the PyPI wheel
# mujoco==3.17.0 (its libmujoco.so.3.17.0 is the one mujoco-rs 7.0.0+mj-3.17.0 is made for;
# the versions must match exactly) in a virtualenv under the project, and a lib/ directory
# with the `libmujoco.so` link mujoco-rs looks for. Nothing is downloaded at build time.
#
#   bash scripts/setup-mujoco.sh          # creates .mujoco/ (≈ 30 s), prints the exports
#   eval "$(bash scripts/setup-mujoco.sh --env)"   # ... and sets them in this shell
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD/.mujoco"
version=3.17.0
lib="$root/lib"
so="$lib/libmujoco.so.$version"

if [[ ! -e "$so" ]]; then
    python3 -m venv "$root/venv" >&2
    "$root/venv/bin/pip" install --quiet --disable-pip-version-check "mujoco==$version" >&2
    wheel_so=$(find "$root/venv" -name "libmujoco.so.$version" -print -quit)
    if [[ -z "$wheel_so" ]]; then
        echo "setup-mujoco: the mujoco==$version wheel has no libmujoco.so.$version" >&2
        exit 1
    fi
    mkdir -p "$lib"
    ln -sf "$wheel_so" "$so"
    ln -sf "libmujoco.so.$version" "$lib/libmujoco.so"
fi

exports="export MUJOCO_DYNAMIC_LINK_DIR=$lib
export LD_LIBRARY_PATH=$lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
if [[ "${1:-}" == "--env" ]]; then
    echo "$exports"
else
    echo "MuJoCo $version is in $lib. Export, then build with --features mujoco:" >&2
    echo "$exports"
fi
