#!/bin/sh
# Make the two local base images this repository's Dockerfile builds on where no image registry is reachable
# (podman on Debian bookworm, as root; Debian's package mirror reachable):
#   localhost/bookworm         debootstrap --variant=minbase bookworm, imported as an image
#   localhost/python-bookworm  that plus Debian's python3 (3.11) and python3-venv
# Then: make image BASE_IMAGE=localhost/python-bookworm (README, "Container and compose").
# Where Docker Hub is reachable none of this is needed: the Dockerfile's default base is python:3.11-slim-bookworm.
#
# Needs: apt-get install podman runc debootstrap. Rerunning it rebuilds nothing that exists (FORCE=1 does).
set -eu

MIRROR="${MIRROR:-http://deb.debian.org/debian}"          # the mirror /etc/apt/sources.list.d/debian.sources names
ROOTFS="${ROOTFS:-/var/tmp/grasp-bookworm-rootfs}"
PODMAN="${PODMAN:-podman}"
# runc rather than crun: crun fails on these machines' cgroups (v1, cgroupfs).
RUNTIME_FLAGS="${RUNTIME_FLAGS:---runtime runc}"
HERE="$(cd "$(dirname "$0")" && pwd)"

if [ "${FORCE:-0}" = 1 ] || ! $PODMAN image exists localhost/bookworm; then
    rm -rf "$ROOTFS"
    debootstrap --variant=minbase bookworm "$ROOTFS" "$MIRROR"
    # The point releases and security fixes too, not only the release as it shipped.
    cat > "$ROOTFS/etc/apt/sources.list" <<SOURCES
deb $MIRROR bookworm main
deb $MIRROR bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
SOURCES
    rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/*
    tar -C "$ROOTFS" -c . | $PODMAN import --change 'CMD ["/bin/bash"]' - localhost/bookworm
    rm -rf "$ROOTFS"
fi

if [ "${FORCE:-0}" = 1 ] || ! $PODMAN image exists localhost/python-bookworm; then
    # shellcheck disable=SC2086  # RUNTIME_FLAGS is a list of flags
    $PODMAN build $RUNTIME_FLAGS --network host -t localhost/python-bookworm \
        -f "$HERE/python-bookworm.Containerfile" "$HERE"
fi
$PODMAN images --filter reference='localhost/*bookworm*'
