#!/usr/bin/env bash
# podman.sh ARGS...: podman with the project's settings (docker/containers.conf: the runc runtime,
# no default ulimits), for the image's build and its containers on this project's machines.
set -euo pipefail
CONTAINERS_CONF="$(cd "$(dirname "$0")/.." && pwd)/docker/containers.conf" exec podman "$@"
