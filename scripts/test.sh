#!/usr/bin/env bash
# The README's second command: set up (idempotent), lint (ruff, ruff.toml),
# then run the whole test suite: the graph and cross-package tests in tests/
# and each package's unit tests in src/<package>/test/ (pytest.ini).
# Extra arguments go to pytest (e.g. scripts/test.sh -k model).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
cd "$here/.."
"$here/in-env" ruff check .
exec "$here/in-env" python -m pytest "$@"
