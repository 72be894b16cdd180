#!/usr/bin/env bash
# Build the muster container image without any registry: static release binaries
# (glibc, -C target-feature=+crt-static) copied into an image FROM scratch.
#
#   scripts/build-images.sh            # builds muster:local
#
# Binaries land in target/docker/x86_64-unknown-linux-gnu/release/ (muster,
# muster-learner, muster-allocator) and target/docker/zenohd/bin/zenohd (zenoh's own
# router, `cargo install zenohd` at the version of the zenoh crate in Cargo.lock).
set -euo pipefail
cd "$(dirname "$0")/.."

TRIPLE=x86_64-unknown-linux-gnu
TARGET_DIR=${MUSTER_DOCKER_TARGET_DIR:-target/docker}
IMAGE=${MUSTER_IMAGE:-muster:local}
export RUSTFLAGS='-C target-feature=+crt-static'
# The release profile of Cargo.toml (debug = 1), so that zenohd shares built
# dependencies with muster where their versions and features agree.
export CARGO_PROFILE_RELEASE_DEBUG=1

zenoh_version=$(awk '/^name = "zenoh"$/ {getline; gsub(/version = |"/, ""); print; exit}' Cargo.lock)
echo "== muster static binaries ($TRIPLE, target dir $TARGET_DIR)"
cargo build --release --locked --target "$TRIPLE" --target-dir "$TARGET_DIR" --workspace --bins

echo "== zenohd $zenoh_version"
if ! "$TARGET_DIR/zenohd/bin/zenohd" --version 2>/dev/null | grep -q "v$zenoh_version"; then
  cargo install zenohd --version "=$zenoh_version" --locked --target "$TRIPLE" \
    --target-dir "$TARGET_DIR" --root "$TARGET_DIR/zenohd"
fi

echo "== image $IMAGE"
ctx=$(mktemp -d)
trap 'rm -rf "$ctx"' EXIT
mkdir -p "$ctx/bin" "$ctx/tmp" "$ctx/var/lib/muster" "$ctx/certs"
for b in muster muster-learner muster-allocator; do
  # Without debug info: the image is about 30 MB per binary instead of 170.
  strip --strip-debug -o "$ctx/bin/$b" "$TARGET_DIR/$TRIPLE/release/$b"
done
strip --strip-debug -o "$ctx/bin/zenohd" "$TARGET_DIR/zenohd/bin/zenohd"
cp -r configs "$ctx/configs"
cp docker/Dockerfile "$ctx/Dockerfile"
docker build --quiet -t "$IMAGE" "$ctx"
docker image ls "$IMAGE"
# Smoke test: the static binaries start in the empty image.
docker run --rm "$IMAGE" /bin/zenohd --version
docker run --rm "$IMAGE" /bin/muster --version
