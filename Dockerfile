# quadsim: multi-stage build. The build stage runs the same cargo command as .ci/run
# (locked dependencies, the workspace's own profiles) with the Rust its base image has;
# the runtime image is distroless (glibc and CA certificates, no shell, no package
# manager, no curl): bundled SQLite and no TLS mean the binary needs nothing else.
#
# Bases: pin each by digest for a reproducible build, e.g.
#   docker buildx imagetools inspect rust:1.95-bookworm --format '{{json .Manifest.Digest}}'
#   docker build --build-arg RUST_IMAGE=rust:1.95-bookworm@sha256:<digest> \
#                --build-arg RUNTIME_IMAGE=gcr.io/distroless/cc-debian12:nonroot@sha256:<digest> .
# and bump them the same way (the digest of the new tag). The defaults are tags: this
# repository's CI has no registry access to resolve a digest (see DECISIONS.md).
# Labels: --build-arg REVISION=$(git rev-parse HEAD) --build-arg SOURCE=<clone URL>.
ARG RUST_IMAGE=rust:1.95-bookworm
ARG RUNTIME_IMAGE=gcr.io/distroless/cc-debian12:nonroot

FROM ${RUST_IMAGE} AS build
# The image's own toolchain, named as rust-toolchain.toml names it: rustup then neither
# fetches another Rust nor the file's rustfmt and clippy (lints are CI's, not the image's).
ENV RUSTUP_TOOLCHAIN=1.95.0
WORKDIR /src
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin quadsim \
    && cp target/release/quadsim /usr/local/bin/quadsim \
    && mkdir -p /empty-data

FROM ${RUNTIME_IMAGE}
ARG VERSION=0.1.0
ARG REVISION=
ARG SOURCE=
LABEL org.opencontainers.image.title="quadsim" \
      org.opencontainers.image.description="Quadrotor simulation service for control and planning research" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.revision="${REVISION}" \
      org.opencontainers.image.source="${SOURCE}" \
      org.opencontainers.image.licenses="MIT OR Apache-2.0"
COPY --from=build /usr/local/bin/quadsim /usr/local/bin/quadsim
# The embedded store's directory, owned by distroless's nonroot user (65532).
COPY --from=build --chown=65532:65532 /empty-data /data
USER 65532:65532
ENV QUADSIM_ADDR=0.0.0.0:8080 \
    QUADSIM_DATA_DIR=/data \
    QUADSIM_LOG_FORMAT=json
VOLUME ["/data"]
EXPOSE 8080
STOPSIGNAL SIGTERM
# `serve`: GET /readyz over loopback. A worker container sets QUADSIM_HEALTH_FILE and the
# same command reads that file instead. Under the OCI image format (podman, buildah,
# Kubernetes) HEALTHCHECK is dropped: there, run this command as an exec probe.
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
    CMD ["quadsim", "healthcheck"]
ENTRYPOINT ["quadsim", "serve"]
