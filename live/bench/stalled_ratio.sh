#!/usr/bin/env bash
# Solver steps/s under `launch` without a viewer vs. with `--live` plus two
# clients that stop reading: an HTTP client stalled mid-request and a
# live-view subscriber on every stream that never reads. Runs interleaved.
# Usage: live/bench/stalled_ratio.sh [SCENE] [END] [REPS]  (binaries from $BIN, default target/release;
# build first: cargo build --release --bins && cargo build --release -p sph-live --examples)
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${BIN:-$here/target/release}
scene=${1:-$here/scene/scenes/default.toml}
end=${2:-0.4}
reps=${3:-3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
rate() { grep -o '[0-9.e+]* particle-steps/s' "$1" | tail -1 | cut -d' ' -f1; }
plain=(); stalled=()
for i in $(seq "$reps"); do
  "$BIN/launch" "$scene" --end "$end" -o "$tmp/a.mcap" 2> "$tmp/a.err" > /dev/null
  plain+=("$(rate "$tmp/a.err")")
  rm -f "$tmp/b.err"
  "$BIN/launch" "$scene" --end "$end" -o "$tmp/b.mcap" --live=0 2> "$tmp/b.err" > "$tmp/b.out" &
  lpid=$!
  until grep -q ' prefix ' "$tmp/b.err" 2>/dev/null; do sleep 0.05; done
  prefix=$(grep -o 'prefix [^:]*' "$tmp/b.err" | head -1 | cut -d' ' -f2)
  "$BIN/examples/stalled_view" "$prefix" & spid=$!
  until grep -q 'live view at' "$tmp/b.err" 2>/dev/null; do sleep 0.05; done
  port=$(grep -o 'http://127.0.0.1:[0-9]*' "$tmp/b.err" | head -1 | cut -d: -f3)
  exec 3<>"/dev/tcp/127.0.0.1/$port"; printf 'GET /frame.png?field=ftle_backward HTTP/1.1\r\n' >&3
  wait "$lpid"
  kill "$spid"; wait "$spid" || true; exec 3>&-
  grep -q "particle frames (solver sent" "$tmp/b.err"
  rec=$(grep -o 'recorder: [0-9]* particle frames (solver sent [0-9]*)' "$tmp/b.err")
  echo "run $i: $rec"
  stalled+=("$(rate "$tmp/b.err")")
done
echo "without a viewer particle-steps/s: ${plain[*]}"
echo "with stalled clients particle-steps/s: ${stalled[*]}"
python3 - "${plain[@]}" -- "${stalled[@]}" <<'PY'
import sys, statistics as st
a = sys.argv[1:]; i = a.index('--'); p = [float(x) for x in a[:i]]; s = [float(x) for x in a[i+1:]]
print(f"median ratio stalled/plain = {st.median(s)/st.median(p):.3f}")
PY
