#!/usr/bin/env bash
# build-python-base.sh [TAG]: a stand-in for python:3.11-slim-bookworm made from Debian's own
# packages, for hosts that reach Debian's mirror but no container registry (the project's machines).
# docker/Dockerfile takes it as its base: --build-arg PYTHON_IMAGE=TAG (scripts/build_image.py does).
#
# Laid out as the official image is used: `python`, `python3` and `pip` on PATH, `python -m venv`
# with ensurepip, Python's headers (C extensions build against them), a site-packages root may
# pip-install into, LANG=C.UTF-8, apt sources for bookworm, its updates and its security archive.
# How it differs from the official image: Debian's Python 3.11.2 with Debian's patches in /usr/bin
# (the official one is the newest 3.11 release, built from source into /usr/local; 3.11.2 has no
# tarfile extraction filters, which came in 3.11.4), Debian's pip 23.0.1 and setuptools 66 (coopt's
# venv upgrades its own pip), system installs go to /usr/local/lib/python3.11/dist-packages, and
# Debian's "externally managed" marker is removed so that pip may install there, as in the
# official image.
#
# Runs as root (debootstrap chroots); about 3 minutes. Does nothing if TAG exists.
set -euo pipefail
tag=${1:-localhost/coopt-python:3.11-bookworm}
podman=("$(dirname "$0")/podman.sh")
if "${podman[@]}" image exists "$tag"; then
    echo "build-python-base: $tag already built"
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "build-python-base: debootstrap needs root; run as root to build $tag" >&2
    exit 1
fi
mirror=http://deb.debian.org/debian
root=$(mktemp -d /var/tmp/coopt-python-base.XXXXXX)
trap 'rm -rf "$root"' EXIT
debootstrap --variant=minbase --include=python3.11,python3.11-venv,libpython3.11-dev,python3-pip,ca-certificates \
    bookworm "$root" "$mirror"
cat > "$root/etc/apt/sources.list" <<SOURCES
deb $mirror bookworm main
deb $mirror bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
SOURCES
ln -sf python3.11 "$root/usr/bin/python"
rm -f "$root"/usr/lib/python3.11/EXTERNALLY-MANAGED
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/var/cache/apt/archives/*.deb
tar -C "$root" -c . | "${podman[@]}" import \
    --change 'ENV LANG=C.UTF-8' \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["python3"]' \
    - "$tag"
"${podman[@]}" run --rm "$tag" sh -c 'python --version && pip --version && python -m venv /tmp/v'
