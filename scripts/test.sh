#!/usr/bin/env bash
# The README's second command: set up (idempotent), then run the whole test
# suite. Extra arguments go to pytest (e.g. scripts/test.sh -k model).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
cd "$here/.."
# The graph as a lab PC runs it: the loop nodes on SCHED_FIFO 50 where this user may
# (README, Real-time scheduling), which is what keeps the 1 kHz loop beside a busy
# process on 2 cores; DEAP_TEST_THREAD_PRIORITY=0 runs everything on the normal scheduler.
export DEAP_TEST_THREAD_PRIORITY=${DEAP_TEST_THREAD_PRIORITY-auto}
exec "$here/in-env" python -m pytest tests "$@"
