#!/bin/sh
# The image's entrypoint (under tini): seed an empty model store with the models the image ships, then run the
# command (uvicorn by default; `dask scheduler` / `dask worker` for the compose stack's trainer).
#
# Why: the store is usually a volume (docker-compose.yml's model_store). The engines copy an image's folder into a
# *new named* volume on first use, but not into a bind mount, nor into a volume that exists already empty, so a
# model name the store lacks is copied in here. A name the store has is never touched (its versions and `latest`
# are the store's own: a job may have published and activated others). Each name is copied into a temporary
# folder and renamed into place, so two replicas starting at once on one store never see half a model.
set -eu

store="${GRASP_MODEL_STORE_DIR:-/srv/model_store}"
shipped=/opt/grasp/model_store

if [ "${GRASP_SEED_MODEL_STORE:-true}" = true ] && [ -d "$shipped" ]; then
    if mkdir -p "$store" 2>/dev/null && [ -w "$store" ]; then
        for source in "$shipped"/*/; do
            name="$(basename "$source")"
            [ -e "$store/$name" ] && continue
            staging="$(mktemp -d "$store/.seed-$name.XXXXXX")"
            chmod 755 "$staging"  # mktemp's 700 would hide the model from a store's other readers
            cp -R "$source." "$staging/"
            if mv -T "$staging" "$store/$name" 2>/dev/null; then
                echo "entrypoint: seeded $store/$name from the image" >&2
            else
                rm -rf "$staging"  # another replica seeded it first
            fi
        done
    else
        echo "entrypoint: model store $store is not writable by uid $(id -u): not seeded (chown a bind mount to" \
             "$(id -u):$(id -g), or set GRASP_SEED_MODEL_STORE=false for a read-only store)" >&2
    fi
fi

exec "$@"
