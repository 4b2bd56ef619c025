#!/usr/bin/env bash
# Run the test suite: bash scripts/test.sh [pytest arguments]
#   bash scripts/test.sh --quick [pytest arguments]   # the contributors' loop: every test not marked slow
# Sets up .venv itself on first use (scripts/setup_venv.sh).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup_venv.sh
args=()
for arg in "$@"; do
    if [[ "$arg" == "--quick" ]]; then
        args+=(-m "not slow")  # the slow tests are listed in tests/conftest.py (SLOW_TESTS, SLOW_FIXTURES, notebooks)
    else
        args+=("$arg")
    fi
done
exec .venv/bin/python -m pytest -p no:cacheprovider ${args[@]+"${args[@]}"}
