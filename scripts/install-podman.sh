#!/usr/bin/env bash
# podman, for building docker/Dockerfile and running docker/compose.yaml's roles as containers on a
# machine without a Docker engine (scripts/build_image.py, tests/image/). runc is the runtime that
# works on the project's machines (docker/containers.conf); debootstrap makes the stand-in base image
# (scripts/build-python-base.sh); podman-compose runs the compose file; the dnsname plugin lets the
# roles find each other by service name (ray-head) on the compose network.
set -euo pipefail
exec bash "$(dirname "$0")/apt-install.sh" "the container image's build and test" \
    podman runc debootstrap podman-compose golang-github-containernetworking-plugin-dnsname
