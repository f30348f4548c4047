#!/usr/bin/env bash
# Hostile clients against `encircle serve` (docs/reliability.md): 40 watchers flooding `list` beside one client's
# state rate alone and after; 8 refused 63 MiB uploads and the server's peak memory growth over its idle level.
# usage: bench/abuse.sh BUILD_DIR [SECONDS]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:-$root/build}
seconds=${2:-5}
tmp=$(mktemp -d)
pid=""
cleanup() { [[ -n $pid ]] && kill "$pid" 2>/dev/null || true; rm -rf "$tmp"; }
trap cleanup EXIT

serve() {  # starts the server with a token (the flood and the uploads come from clients without it)
  "$build/encircle" serve --port 0 --speed 10 --scenario "$root/bench/paper-long.json" --control-token secret \
    --logs "$tmp/logs" "$@" >"$tmp/out" 2>"$tmp/err" &
  pid=$!
  for _ in $(seq 100); do
    port=$(grep -o '127.0.0.1:[0-9]*' "$tmp/out" 2>/dev/null | head -1 | cut -d: -f2) && [[ -n $port ]] && return
    sleep 0.1
  done
  echo "abuse: the server did not start" >&2; exit 1
}

serve
"$build/bench/encircle_abuse" flood --port "$port" --watchers 40 --seconds "$seconds"
"$build/bench/encircle_abuse" uploads --port "$port" --pid "$pid" --count 8 --mib 63
