#!/usr/bin/env bash
# apt-install.sh WHAT PACKAGE...: install those of Debian's PACKAGEs that are missing, as root, once
# per machine; does nothing when all are there. WHAT says what they are for, in the error a non-root
# user gets. The set-up's system packages go through here (install-chromium.sh, install-render-libs.sh, install-podman.sh).
set -euo pipefail
what=$1
shift
missing=()
for package in "$@"; do
    if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$package")
    fi
done
if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "$(basename "$0"): $what needs ${missing[*]}; run as root to install them with apt-get" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
