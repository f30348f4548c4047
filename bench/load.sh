#!/usr/bin/env bash
# WebSocket load: the encircle server and a minimal Node.js `ws` broadcaster (the baseline), the same load in the
# same run: 100, 300 and 1000 clients for SECONDS each, and encircle's Foxglove protocol at the same counts.
# Prints one JSON line per measurement.
# usage: bench/load.sh BUILD_DIR [SECONDS] [CLIENT_COUNTS...]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:-$root/build}; shift || true
seconds=${1:-10}; shift || true
counts=("$@"); ((${#counts[@]})) || counts=(100 300 1000)
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
tmp=$(mktemp -d)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; rm -rf "$tmp"; }
trap cleanup EXIT

wait_port() {  # file pattern -> port
  for _ in $(seq 100); do
    p=$(grep -o '127.0.0.1:[0-9]*' "$1" 2>/dev/null | head -1 | cut -d: -f2) && [[ -n $p ]] && { echo "$p"; return; }
    sleep 0.1
  done
  echo "no port in $1" >&2; exit 1
}

# The encircle server: the paper's scenario at 10x (100 steps/s), states at its 30 Hz display rate.
"$build/encircle" serve --port 0 --speed 10 --scenario "$root/bench/paper-long.json" >"$tmp/encircle.out" 2>"$tmp/encircle.err" &
pids+=($!); enc_pid=$!
enc_port=$(wait_port "$tmp/encircle.out")

# One real state message as the baseline's payload, so both send the same bytes.
NODE_PATH="$root/web/node_modules" node -e '
  const WebSocket = require("ws"); const ws = new WebSocket(process.argv[1]);
  ws.on("message", (d) => { const t = d.toString(); if (t.includes("\"type\":\"state\"") && t.includes("\"k\":")) {
    require("fs").writeFileSync(process.argv[2], t); process.exit(0); } });' "ws://127.0.0.1:$enc_port/ws" "$tmp/state.json"
echo "{\"state_bytes\": $(wc -c <"$tmp/state.json")}"

NODE_PATH="$root/web/node_modules" node "$root/bench/node_broadcaster.js" "$tmp/state.json" >"$tmp/node.out" 2>&1 &
pids+=($!); node_pid=$!
node_port=$(wait_port "$tmp/node.out")
# ... and each of the 100 steps a second as its own message, the state without its batch of steps.
NODE_PATH="$root/web/node_modules" node "$root/bench/node_broadcaster.js" "$tmp/state.json" 100 >"$tmp/node100.out" 2>&1 &
pids+=($!); node100_pid=$!
node100_port=$(wait_port "$tmp/node100.out")

"$build/bench/ws_load" --port "$enc_port" --clients 1 --seconds "$seconds" --pid "$enc_pid" --label "encircle, 1 client (loop rate reference)"
for n in "${counts[@]}"; do
  "$build/bench/ws_load" --port "$enc_port" --clients "$n" --seconds "$seconds" --pid "$enc_pid" --label encircle
  # The same server to Foxglove clients subscribed to /state and /scene (counted: /state's frames).
  "$build/bench/ws_load" --port "$enc_port" --clients "$n" --seconds "$seconds" --pid "$enc_pid" --label "encircle, Foxglove protocol" --foxglove 1
  "$build/bench/ws_load" --port "$node_port" --clients "$n" --seconds "$seconds" --pid "$node_pid" --label "node ws baseline"
  "$build/bench/ws_load" --port "$node100_port" --clients "$n" --seconds "$seconds" --pid "$node100_pid" --label "node ws, a message per step"
done
