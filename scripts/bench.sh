#!/usr/bin/env bash
# Set up (idempotent), then run every benchmark of bench/ (not tests): each
# prints its figures and writes bench/results/<name>.json; at the end the
# table of targets (bench/README.md) with met / MISSED. `make bench` runs this.
#
# Environment:
#   BENCH_DURATION     seconds of the closed-loop measurement, per arrangement
#                      (default 60)
#   BENCH_ARRANGEMENT  the closed loop's arrangements: processes (one process
#                      per node), composed (`ros2 run deap_bench bench
#                      --controller --recorder`) or both, one after the other
#                      (default both)
#   BENCH_FLOOR_S      seconds of the ping-pong floor (default 20)
#   BENCH_MAX_LOAD     wait until the 1-minute load average is below this
#                      before measuring (default 1.5; the machine's other work
#                      inflates every figure) ...
#   BENCH_MAX_WAIT_S   ... for at most this long, then measure anyway (default
#                      600; 0 = do not wait)
# Extra arguments go to bench/closed_loop_latency.py.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
cd "$here/.."

duration=${BENCH_DURATION:-60}
floor_s=${BENCH_FLOOR_S:-20}
arrangement=${BENCH_ARRANGEMENT:-both}
max_load=${BENCH_MAX_LOAD:-1.5}
max_wait_s=${BENCH_MAX_WAIT_S:-600}

say() { printf '\n\033[1m[bench]\033[0m %s\n' "$*"; }

echo "machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name:[[:space:]]*//p'), load average $(cut -d' ' -f1-3 /proc/loadavg)"
if [ "$max_wait_s" != 0 ]; then
  "$here/in-env" python bench/common.py wait-quiet --max-load "$max_load" --max-wait-s "$max_wait_s"
fi

failed=()
started=$(date +%s)
run() {  # run NAME SCRIPT ARGS...: one benchmark; a failure is reported at the end
  local name=$1
  shift
  say "$name: $* (load average $(cut -d' ' -f1 /proc/loadavg))"
  if ! "$here/in-env" python "$@"; then
    failed+=("$name")
  fi
}

run plant_speed bench/plant_speed.py
run recorder_throughput bench/recorder_throughput.py
run analysis_speed bench/analysis_speed.py
run subscription_cost bench/subscription_cost.py
run live_view_cost bench/live_view_cost.py
run study_speed bench/study_speed.py
run wakeup_latency bench/wakeup_latency.py --seconds 30
run closed_loop_latency bench/closed_loop_latency.py --duration "$duration" --floor-duration "$floor_s" \
  --arrangement "$arrangement" "$@"

say "targets (bench/README.md), from bench/results/*.json:"
"$here/in-env" python bench/common.py targets --since "$started" || true
if [ ${#failed[@]} -gt 0 ]; then
  echo "benchmarks that failed to run: ${failed[*]}" >&2
  exit 1
fi
