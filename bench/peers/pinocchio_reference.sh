#!/usr/bin/env bash
# Regenerates crates/model/tests/reference/{ur5,panda}.json with Pinocchio.
#
# Makes a throwaway virtualenv in a temp dir, installs the pinned peers from
# PyPI and runs bench/peers/pinocchio_reference.py, which reads the URDFs from
# this repository's copies (crates/model/robots/...). Deterministic: running
# it twice gives the same bytes.
#
# Usage: bash bench/peers/pinocchio_reference.sh [OUT_DIR]
#   OUT_DIR defaults to crates/model/tests/reference.
#   PYTHON=python3.11 picks the interpreter for the virtualenv.
set -euo pipefail

PIN_VERSION=4.1.0
ERD_VERSION=6.0.0

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="${1:-$repo/crates/model/tests/reference}"
python="${PYTHON:-python3}"

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "pin==$PIN_VERSION" "example-robot-data==$ERD_VERSION"

mkdir -p "$out"
"$tmp/venv/bin/python" "$here/pinocchio_reference.py" "$out"
