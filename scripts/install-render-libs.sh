#!/usr/bin/env bash
# Software OpenGL for RoboGrammar's renderer (envs/robogrammar/render.py draws MuJoCo's scene
# offscreen on the CPU, no display and no GPU): OSMesa, and Mesa's EGL with its llvmpipe driver
# (MUJOCO_GL=egl). The other problems draw without OpenGL.
set -euo pipefail
exec bash "$(dirname "$0")/apt-install.sh" "coopt render's software OpenGL" \
    libosmesa6 libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0
