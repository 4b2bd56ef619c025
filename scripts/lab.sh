#!/usr/bin/env bash
# Open the lessons in JupyterLab: bash scripts/lab.sh [lessons/NN_name.ipynb] [jupyter lab arguments]
# With no argument it opens lessons/. Sets up .venv itself on first use (scripts/setup_venv.sh).
# Jupyter refuses to start as root without --allow-root (a container, a CI machine): added then.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup_venv.sh
args=("$@")
[ ${#args[@]} -eq 0 ] && args=(lessons/)
[ "$(id -u)" -eq 0 ] && args=(--allow-root "${args[@]}")
# notebooks open unmodified: the kernel's language_info is filled in when one is read (contractive_mpc/lab.py)
exec .venv/bin/python -m jupyterlab --ServerApp.contents_manager_class=contractive_mpc.lab.LessonContentsManager "${args[@]}"
