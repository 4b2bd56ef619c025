#!/usr/bin/env bash
# Build the course site into docs/_build/html: bash scripts/docs.sh [sphinx-build arguments]
# Every lesson is executed (full length; CONTRACTIVE_MPC_FAST=1 bash scripts/docs.sh for the short runs);
# a warning, a broken cross-reference or an execution error fails the build.
# Sets up .venv itself on first use (scripts/setup_venv.sh). Open docs/_build/html/index.html.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup_venv.sh
exec .venv/bin/python -m sphinx -b html -c docs -W --keep-going -n -q -d docs/_build/doctrees "$@" . docs/_build/html
