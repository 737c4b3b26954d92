#!/usr/bin/env bash
# Headless Chromium for the dashboard test (tests/test_dashboard.py drives it
# through Python playwright with executable_path=/usr/bin/chromium; playwright
# never downloads a browser of its own). Installs Debian's chromium and
# chromium-driver once per machine, as root; does nothing when already there.
set -euo pipefail
if [ -x /usr/bin/chromium ]; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "install-chromium.sh: /usr/bin/chromium is missing; run as root to install Debian's chromium" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends chromium chromium-driver
