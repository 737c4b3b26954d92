#!/usr/bin/env bash
# Headless Chromium for the dashboard test (tests/test_dashboard.py drives it
# through Python playwright with executable_path=/usr/bin/chromium; playwright
# never downloads a browser of its own). Installs Debian's chromium and
# chromium-driver once per machine, as root; does nothing when already there.
set -euo pipefail
if [ -x /usr/bin/chromium ]; then
    exit 0
fi
exec bash "$(dirname "$0")/apt-install.sh" "the dashboard test's /usr/bin/chromium" chromium chromium-driver
