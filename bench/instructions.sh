#!/usr/bin/env bash
# Instructions per closed-loop step of `encircle run --scenario scenarios/paper.json --summary`, counted by
# callgrind (repeatable, whatever else the machine does): the run at 12,000 steps minus the run at 2,000, over
# 10,000. Uses bench/run_cost.cpp (the same path without the image codecs valgrind cannot run here).
# usage: bench/instructions.sh BUILD_DIR [SCENARIO]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:-$root/build}
scenario=${2:-$root/scenarios/paper.json}
count() {
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$build/bench/encircle_run_cost" "$scenario" "$1" 2>&1 >/dev/null |
    sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
small=$(count 2000)
large=$(count 12000)
echo "{\"bench\": \"instructions per step\", \"scenario\": \"$(basename "$scenario")\", \"at_2000\": $small, \"at_12000\": $large, \"per_step\": $(( (large - small) / 10000 ))}"
