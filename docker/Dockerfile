# The muster image: muster's binaries in an empty root file system (no base image, so it
# builds with no container registry). Built by scripts/build-images.sh, which prepares
# the build context (bin/, configs/, tmp/, var/lib/muster/, certs/, and the shared
# libraries of dynamic binaries when it is given them).
#
# /bin/muster            the CLI: feed, health, allocate, ... (also `serve learner|allocator`,
#                        and `serve router`: zenoh's router runtime, as zenohd runs it)
# /bin/muster-learner    the learner service
# /bin/muster-allocator  the allocator service
# /configs               configs/ of the repository (settings and zenoh JSON5)
FROM scratch
COPY bin/ /bin/
# Shared libraries and the loader of dynamic binaries (empty for static ones).
COPY root/ /
COPY configs/ /configs/
# Writable places for an unprivileged user (65534, "nobody"): temporary files and the
# learner's durable state (mount a volume on /var/lib/muster).
COPY --chown=65534:65534 tmp/ /tmp/
COPY --chown=65534:65534 var/ /var/
# The fleet's certificates (docker-compose.yml mounts a volume here, which takes this
# ownership on first use, so that `muster certs` can write it as that user).
COPY --chown=65534:65534 certs/ /certs/
USER 65534:65534
ENV MUSTER_LOG=info
WORKDIR /
ENTRYPOINT []
CMD ["/bin/muster", "--help"]
