#!/usr/bin/env bash
# Software OpenGL for RoboGrammar's renderer (envs/robogrammar/render.py draws MuJoCo's scene
# offscreen on the CPU, no display and no GPU): Mesa's EGL with its llvmpipe driver, and OSMesa
# as the fallback where EGL finds no device. Installs Debian's packages once per machine, as
# root; does nothing when they are all there. The other problems draw without OpenGL.
set -euo pipefail
packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libosmesa6)
missing=()
for package in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$package")
    fi
done
if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "install-render-libs.sh: missing ${missing[*]}; run as root to install them with apt-get" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
