#!/usr/bin/env bash
# Re-runs every command whose output the README's result tables quote, into one directory
# (default out/readme-figures), one text file per command, so that a change that moves results
# (a new noise draw, a different integration) can be re-measured in one go (≈ 1 min on 2 cores,
# ≈ 3 with MuJoCo). It prints each command as it runs it; the tables are then copied by hand.
#
#   bash scripts/readme-figures.sh [OUT]            # the built-in plant only
#   MUJOCO=1 bash scripts/readme-figures.sh [OUT]   # also the MuJoCo rows (needs the feature)
#
# Wall-time figures (real-time factors, suite times) come from `visforce bench` and
# `/usr/bin/time` on an otherwise idle machine: run those apart (BENCHMARKS.md says how).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/readme-figures}
mkdir -p "$out"
features=()
if [[ "${MUJOCO:-0}" == 1 ]]; then
    eval "$(bash scripts/setup-mujoco.sh --env)"
    features=(--features visforce-cli/mujoco)
fi
cargo build --release -p visforce-cli "${features[@]}"
v=target/release/visforce
arms=(puma560 ur5 panda)

run() { # NAME COMMAND...: stdout and stderr of COMMAND to $out/NAME.txt
    local name=$1
    shift
    echo "  $name: $*"
    "$@" > "$out/$name.txt" 2>&1 || true
}

echo "The paper's experiments and On any arm (five seeds, worst per cell):"
for arm in "${arms[@]}"; do
    run "paper5-$arm" $v paper --seeds 1,2,3,4,5 --set robot.model="$arm" --out "$out/paper5-$arm"
done
echo "A wrong model (masses ×0.9 / ×1.1, u = 0.15):"
for arm in "${arms[@]}"; do
    for scale in 0.9 1.1; do
        run "mass-$arm-$scale" $v paper --set robot.model="$arm" \
            --set controller.model_mass_scale="$scale" --set controller.model_uncertainty=0.15 \
            --out "$out/mass-$arm-$scale"
    done
done
echo "Results with the path given, and the original PUMA's encoders:"
for scenario in flat sloped curved camera-moved; do
    run "known-$scenario" $v run "$scenario" --set task.guidance=known_path --json \
        --out "$out/known-$scenario"
done
for scenario in flat sloped curved; do
    for estimator in observer filtered_difference; do
        run "encoders-$scenario-$estimator" $v run "$scenario" --set task.guidance=known_path \
            --set encoder.resolution_rad=1e-4 --set controller.velocity_estimator="$estimator" \
            --json --out "$out/encoders-$scenario-$estimator"
    done
done
echo "The fault catalogue:"
engines=(builtin)
[[ "${MUJOCO:-0}" == 1 ]] && engines+=(mujoco)
for arm in "${arms[@]}"; do
    for engine in "${engines[@]}"; do
        run "faults-$arm-$engine" $v faults --set robot.model="$arm" --set sim.engine="$engine" \
            --out "$out/faults-$arm-$engine"
    done
done
echo "Both plants (paper, seed 1) and the bump:"
for arm in "${arms[@]}"; do
    for engine in "${engines[@]}"; do
        run "plants-$arm-$engine" $v paper --set robot.model="$arm" --set sim.engine="$engine" \
            --out "$out/plants-$arm-$engine"
        run "bump-$arm-$engine" $v run flat --set surface.kind=bump --set sim.engine="$engine" \
            --set robot.model="$arm" --json --out "$out/bump-$arm-$engine"
    done
done
echo "The sweep example:"
rm -rf "$out/sweep"
run sweep $v sweep examples/sweep-stiffness-slope-camera.toml --out "$out/sweep"
echo "Done: $out (each NAME.txt; the sweep's report in $out/sweep/report.md)."
