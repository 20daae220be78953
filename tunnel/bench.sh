#!/usr/bin/env bash
# Throughput of the tunnel against one host (issue 19), as ratios of
# interleaved runs on this machine:
#  1. a stream of NX x NY-particle frames (default 1000 x 1000 = 1 M) from the
#     synthetic publisher to a counting subscriber (frame-sink): in one
#     iceoryx2 domain, then across the tunnel between two domains (their own
#     prefixes and roots) on 127.0.0.1; MB/s from the first frame to the end;
#  2. the default scene under launch: on one host, then split by
#     `launch --serve` / `launch --attach`; wall time of the whole run.
# Usage: tunnel/bench.sh [ROUNDS]   (NX, NY, FRAMES, END from the environment)
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-2}
NX=${NX:-1000}; NY=${NY:-1000}; FRAMES=${FRAMES:-20}; END=${END:-1.0}
T=target/release
cargo build --release -q --bin synthetic-solver --bin frame-sink --bin tunnel \
  --bin launch --bin solver --bin ftle-daemon --bin recorder
W=$(mktemp -d /tmp/slcs-bench.XXXX)
trap 'pkill -f "tunnel --prefix slb_" 2>/dev/null || true; rm -rf "$W"' EXIT
rate() { sed -n 's/.* \([0-9.]*\) MB\/s.*/\1/p' "$1"; }

stream_local() {
  local p=slb_l$1_
  $T/frame-sink --ipc-prefix $p > "$W/sink" &
  local sink=$!
  $T/synthetic-solver --ipc-prefix $p --ipc-subscribers 1 --nx $NX --ny $NY --frames $FRAMES 2>/dev/null
  wait $sink
  rate "$W/sink"
}

stream_tunnel() {
  local a=slb_a$1_ b=slb_b$1_
  mkdir -p "$W/a" "$W/b"
  SPH_LCS_SHM_ROOT=$W/b $T/tunnel --prefix $b --listen 0 2> "$W/tb" &
  local tb=$!
  until grep -q "tunnel listening" "$W/tb"; do sleep 0.05; done
  local port; port=$(sed -n 's/tunnel listening .*:\([0-9]*\)$/\1/p' "$W/tb")
  SPH_LCS_SHM_ROOT=$W/a $T/tunnel --prefix $a --connect 127.0.0.1:$port 2> "$W/ta" &
  local ta=$!
  SPH_LCS_SHM_ROOT=$W/b $T/frame-sink --ipc-prefix $b > "$W/sink" &
  local sink=$!
  SPH_LCS_SHM_ROOT=$W/a $T/synthetic-solver --ipc-prefix $a --ipc-subscribers 1 --nx $NX --ny $NY --frames $FRAMES 2>/dev/null
  wait $sink
  kill -TERM $ta; wait $ta $tb || true
  rate "$W/sink"
}

launch_local() {
  local t0; t0=$(date +%s.%N)
  $T/launch --end $END -o "$W/l.mcap" --overwrite > /dev/null 2>&1
  echo "$(date +%s.%N) - $t0" | bc
}

launch_split() {
  local t0; t0=$(date +%s.%N)
  mkdir -p "$W/sa" "$W/sb"
  SPH_LCS_SHM_ROOT=$W/sa $T/launch --end $END --serve 0 > /dev/null 2> "$W/serve" &
  local s=$!
  until grep -q "tunnel listening on" "$W/serve"; do sleep 0.05; done
  local port; port=$(sed -n 's/.*tunnel listening on [0-9.]*:\([0-9]*\);.*/\1/p' "$W/serve")
  SPH_LCS_SHM_ROOT=$W/sb $T/launch --end $END --attach 127.0.0.1:$port -o "$W/r.mcap" --overwrite > /dev/null 2>&1
  wait $s
  echo "$(date +%s.%N) - $t0" | bc
}

echo "stream of $NX x $NY particles, $FRAMES frames: MB/s (one host | tunnel | ratio)"
for r in $(seq "$ROUNDS"); do
  l=$(stream_local $r); t=$(stream_tunnel $r)
  echo "  round $r: $l | $t | $(echo "scale=3; $t / $l" | bc)"
done
echo "default scene to t = $END under launch: wall s (one host | --serve/--attach | ratio)"
for r in $(seq "$ROUNDS"); do
  l=$(launch_local); t=$(launch_split)
  echo "  round $r: $l | $t | $(echo "scale=3; $t / $l" | bc)"
done
