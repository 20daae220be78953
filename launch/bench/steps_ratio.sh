#!/usr/bin/env bash
# Solver steps/s standalone vs. under `launch` (FTLE every frame + recording).
# Usage: launch/bench/steps_ratio.sh [SCENE] [END] [REPS]   (binaries from $BIN, default target/release)
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${BIN:-$here/target/release}
scene=${1:-$here/scene/scenes/dam_break_2d.toml}
end=${2:-0.3}
reps=${3:-3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
rate() { grep -o '[0-9.e+]* particle-steps/s' | tail -1 | cut -d' ' -f1; }
alone=(); piped=()
for i in $(seq "$reps"); do
  alone+=("$("$BIN/solver" "$scene" --end "$end" --quiet 2>&1 | rate)")
  piped+=("$("$BIN/launch" "$scene" --end "$end" -o "$tmp/run.mcap" 2>&1 | rate)")
done
echo "standalone particle-steps/s: ${alone[*]}"
echo "under launch particle-steps/s: ${piped[*]}"
python3 - "${alone[@]}" -- "${piped[@]}" <<'PY'
import sys, statistics as st
a = sys.argv[1:]; i = a.index('--'); s = [float(x) for x in a[:i]]; l = [float(x) for x in a[i+1:]]
print(f"median ratio launch/standalone = {st.median(l)/st.median(s):.3f}")
PY
