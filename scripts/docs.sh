#!/usr/bin/env bash
# Build the course site: bash scripts/docs.sh [sphinx-build arguments], then open docs/_build/html/index.html
# Every lesson is executed, at full length (CONTRACTIVE_MPC_FAST=1 bash scripts/docs.sh: the shortened runs).
# A warning, an unresolved cross-reference or an error in a lesson fails the build (-W -n).
# DOCS_BUILD_DIR (default docs/_build) takes the output elsewhere; html/ and doctrees/ go below it.
# Sets up .venv itself on first use (scripts/setup_venv.sh).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup_venv.sh
out="${DOCS_BUILD_DIR:-docs/_build}"
case "${CONTRACTIVE_MPC_FAST:-}" in  # the rule of contractive_mpc/settings.py
    1|[Tt][Rr][Uu][Ee]|[Yy][Ee][Ss]) mode="in fast mode" ;;
    *) mode="at full length" ;;
esac
echo "scripts/docs.sh: building $out/html, the ten lessons executed $mode"
# ipykernel logs "Kernel is running over TCP without encryption" each time a lesson's kernel starts (a
# local kernel on the loopback interface): a line of the kernel's log, not of the build, dropped here.
# sed keeps sphinx-build's exit status the pipeline's (pipefail).
{ .venv/bin/python -m sphinx -b html -c docs -W --keep-going -n -q -d "$out/doctrees" "$@" . "$out/html" \
    2>&1 1>&3 3>&- | sed -u '/Kernel is running over TCP without encryption/d' 1>&2; } 3>&1
echo "scripts/docs.sh: done, open $out/html/index.html"
