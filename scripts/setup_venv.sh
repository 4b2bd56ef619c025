# Sourced by scripts/test.sh and scripts/figures.sh: make .venv hold exactly environment.txt
# and the package (editable). A stamp file records which environment.txt + pyproject.toml were
# installed, so later runs skip the install. Expects to run from the repository root.
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "contractive_mpc needs Python >= 3.11, found " + sys.version.split()[0])'
    echo "scripts: creating .venv with $("$PYTHON" --version)"
    "$PYTHON" -m venv .venv
fi
stamp=".venv/.installed-$(cat environment.txt pyproject.toml | sha256sum | cut -c1-64)"
if [ ! -f "$stamp" ]; then
    echo "scripts: installing environment.txt and the package into .venv"
    .venv/bin/python -m pip install --disable-pip-version-check -q -r environment.txt
    .venv/bin/python -m pip install --disable-pip-version-check -q --no-deps -e .
    rm -f .venv/.installed-*
    touch "$stamp"
fi
# The grader's sandbox gives each submission a view of its own files only (its own mount and PID
# namespaces, docs/instructor.md) with bubblewrap: installed here when missing and we are root
# (as on CI). Without it the grader says so in each result, and refuses to grade as root when the
# sandbox user cannot reach .venv (a checkout inside a 0700 folder).
if ! command -v bwrap >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "scripts: installing bubblewrap (the grader's sandbox)"
    if ! { DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 update -qq \
           && DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y -qq bubblewrap; } >/dev/null; then
        echo "scripts: could not install bubblewrap; the grader's sandbox runs without a view of its own"
    fi
fi
