#!/usr/bin/env bash
# Soak: the server runs a scenario at 50x real time (500 steps/s) with recording on and 20 clients for HOURS; each
# minute it prints one JSON line: the server's resident memory and open descriptors, the recording's growth
# (lines per second), and from bench/ws_load over that minute the frame rate of the worst and median client, the
# p99 delivery latency and the loop's step rate seen in the states (loop_steps_per_s; 500 when on time). Flat
# memory and descriptors are the target (docs/reliability.md).
# usage: bench/soak.sh BUILD_DIR [HOURS]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:-$root/build}
hours=${2:-1}
tmp=$(mktemp -d)
pid=""
cleanup() { [[ -n $pid ]] && kill "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT

"$build/encircle" serve --port 0 --speed 50 --repeat --record "$tmp/logs" --scenario "$root/bench/paper-long.json" \
  >"$tmp/out" 2>"$tmp/err" &
pid=$!
port=""
for _ in $(seq 100); do
  port=$(grep -o '127.0.0.1:[0-9]*' "$tmp/out" 2>/dev/null | head -1 | cut -d: -f2) && [[ -n $port ]] && break
  sleep 0.1
done
[[ -n $port ]] || { echo "soak: the server did not start: $(cat "$tmp/err")" >&2; exit 1; }

lines() { cat "$tmp"/logs/*.jsonl 2>/dev/null | wc -l; }
minutes=$(awk "BEGIN { print int($hours * 60 + 0.5) }")
before=$(lines)
for ((m = 1; m <= minutes; m++)); do
  load=$("$build/bench/ws_load" --port "$port" --clients 20 --seconds 60 --pid "$pid" --label "minute $m")
  kill -0 "$pid" 2>/dev/null || { echo "soak: the server died: $(tail -5 "$tmp/err")" >&2; exit 1; }
  rss=$(awk '/VmRSS/ { print $2 }' "/proc/$pid/status")
  fds=$(ls "/proc/$pid/fd" | wc -l)
  now=$(lines)
  printf '{"minute": %d, "rss_kib": %s, "fds": %s, "recorded_lines_per_s": %.1f, "load": %s}\n' \
    "$m" "$rss" "$fds" "$(awk "BEGIN { print ($now - $before) / 60 }")" "$load"
  before=$now
done
