#!/usr/bin/env bash
# The README's second command: set up (idempotent), then run the whole test
# suite. Extra arguments go to pytest (e.g. scripts/test.sh -k model).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
cd "$here/.."
exec "$here/in-env" python -m pytest tests "$@"
