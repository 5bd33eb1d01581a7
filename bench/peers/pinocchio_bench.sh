#!/usr/bin/env bash
# Issue 11: visforce against Pinocchio 4.1.0, side by side, on the PUMA 560, UR5 and Panda.
#
# Makes a throwaway virtualenv, installs pin==4.1.0 and cmeel-eigen from PyPI (their headers
# and libraries), builds bench/peers/pinocchio_bench.cpp natively (g++ -O3 -DNDEBUG, no -march:
# visforce's release build has no target-cpu either), and for each arm:
#   1. builds the same arm on both sides: `visforce model export --armature` → Pinocchio;
#   2. checks that both agree on 16 seeded states (RNEA, CRBA, the tip Jacobian, and ABA of
#      visforce's torques giving back the accelerations);
#   3. times both in the same run, interleaved (visforce bench, Pinocchio, three rounds; the
#      median round), and prints the ratio visforce / Pinocchio per algorithm.
# Not run in CI; its output goes in BENCHMARKS.md. Usage: bash bench/peers/pinocchio_bench.sh
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
python="${PYTHON:-python3}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check "pin==4.1.0" cmeel-eigen
prefix="$("$tmp/venv/bin/python" -c 'import cmeel, os; print(os.path.join(os.path.dirname(cmeel.__file__), "..", "cmeel.prefix"))')"
prefix="$(cd "$prefix" && pwd)"

# Boost.MPL limits as Pinocchio's CMake config sets them; the algorithms instantiated here, with
# these flags (not PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION's precompiled ones). ≈ 2.5 min.
g++ -O3 -DNDEBUG -std=c++17 -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
    -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
    -I"$prefix/include" -I"$prefix/include/eigen3" \
    "$here/pinocchio_bench.cpp" -o "$tmp/pinocchio_bench" \
    -L"$prefix/lib" -Wl,-rpath,"$prefix/lib" -lpinocchio_default

(cd "$repo" && cargo build --release --locked -p visforce-cli --quiet)
visforce="$repo/target/release/visforce"

for arm in puma560 ur5 panda; do
    "$visforce" model export --robot "$arm" --armature > "$tmp/$arm.json"
    "$python" "$here/pinocchio_bench_io.py" arm "$tmp/$arm.json" > "$tmp/$arm.txt"
    "$python" "$here/pinocchio_bench_io.py" states "$tmp/$arm.json" "$tmp/$arm.states" > "$tmp/$arm.jsonl"
    "$visforce" model eval --robot "$arm" --armature < "$tmp/$arm.jsonl" > "$tmp/$arm.visforce"
    "$python" "$here/pinocchio_bench_io.py" taus "$tmp/$arm.visforce" > "$tmp/$arm.taus"
    "$tmp/pinocchio_bench" check "$tmp/$arm.txt" "$tmp/$arm.states" "$tmp/$arm.taus" > "$tmp/$arm.pinocchio"
    "$python" "$here/pinocchio_bench_io.py" compare "$arm" "$tmp/$arm.visforce" "$tmp/$arm.pinocchio" "$tmp/$arm.states"
    for round in 1 2 3; do
        "$visforce" bench --json --robot "$arm" >> "$tmp/$arm.visforce_times"
        "$tmp/pinocchio_bench" time "$tmp/$arm.txt" "$tmp/$arm.states" | grep '^{' >> "$tmp/$arm.pinocchio_times"
    done
done
"$python" "$here/pinocchio_bench_io.py" table "$tmp" puma560 ur5 panda
