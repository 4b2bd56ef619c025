#!/usr/bin/env bash
# Debian's headless browser for tests/test_site.py: chromium and its chromedriver, installed when missing.
# Needs root (CI runs as root with the package registries reachable); prints what it does.
set -euo pipefail
if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "install_chromium.sh: chromium or chromedriver missing; as root: apt-get update && apt-get install -y chromium chromium-driver" >&2
    exit 3
fi
echo "install_chromium.sh: installing Debian's chromium and chromium-driver"
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q chromium chromium-driver
