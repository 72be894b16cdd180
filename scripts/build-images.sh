#!/usr/bin/env bash
# Build the muster container image without any registry: muster's binaries copied into an
# image FROM scratch.
#
#   scripts/build-images.sh            # builds muster:local from static release binaries
#   MUSTER_BINARIES_DIR=target/debug scripts/build-images.sh
#                                      # ... from binaries already built (CI: the test
#                                      # build's), with the shared libraries they link
#
# Static binaries (the default, for deployment) are glibc with -C target-feature=+crt-static
# and land in target/docker/x86_64-unknown-linux-gnu/release/ (muster, muster-learner,
# muster-allocator). The image's zenoh router is `muster serve router` (zenoh's router
# runtime, as zenohd runs it), so zenohd is not built.
set -euo pipefail
cd "$(dirname "$0")/.."

TRIPLE=x86_64-unknown-linux-gnu
TARGET_DIR=${MUSTER_DOCKER_TARGET_DIR:-target/docker}
IMAGE=${MUSTER_IMAGE:-muster:local}
BINS="muster muster-learner muster-allocator"

ctx=$(mktemp -d)
trap 'rm -rf "$ctx"' EXIT
mkdir -p "$ctx/bin" "$ctx/tmp" "$ctx/var/lib/muster" "$ctx/certs" "$ctx/root"

if [ -n "${MUSTER_BINARIES_DIR:-}" ]; then
  echo "== muster binaries from $MUSTER_BINARIES_DIR (dynamic, with their shared libraries)"
  for b in $BINS; do
    [ -x "$MUSTER_BINARIES_DIR/$b" ] || { echo "no $MUSTER_BINARIES_DIR/$b: build it first" >&2; exit 1; }
    strip --strip-debug -o "$ctx/bin/$b" "$MUSTER_BINARIES_DIR/$b"
    # The libraries and the loader, at the paths the binary names (ldd: "lib => /path"
    # or "/path" for the loader).
    ldd "$MUSTER_BINARIES_DIR/$b" | awk '/=> \// {print $3} /^[ \t]*\// {print $1}' | while read -r lib; do
      mkdir -p "$ctx/root$(dirname "$lib")"
      cp -L "$lib" "$ctx/root$lib"
    done
  done
else
  export RUSTFLAGS='-C target-feature=+crt-static'
  echo "== muster static binaries ($TRIPLE, target dir $TARGET_DIR)"
  cargo build --release --locked --target "$TRIPLE" --target-dir "$TARGET_DIR" --workspace --bins --all-features
  for b in $BINS; do
    # Without debug info: the image is about 30 MB per binary instead of 170.
    strip --strip-debug -o "$ctx/bin/$b" "$TARGET_DIR/$TRIPLE/release/$b"
  done
fi

echo "== image $IMAGE"
cp -r configs "$ctx/configs"
cp docker/Dockerfile "$ctx/Dockerfile"
docker build --quiet -t "$IMAGE" "$ctx"
docker image ls "$IMAGE"
# Smoke test: the binaries start in the empty image.
docker run --rm "$IMAGE" /bin/muster --version
docker run --rm "$IMAGE" /bin/muster serve router --help >/dev/null
