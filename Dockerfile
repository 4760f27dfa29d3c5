# quadsim: multi-stage build. The build stage runs the same cargo commands as .ci/run
# (locked dependencies, the workspace's own profiles); the runtime image holds only the
# binary: bundled SQLite and no TLS mean no system libraries beyond libc.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin quadsim \
    && cp target/release/quadsim /usr/local/bin/quadsim

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /data && chown 65532:65532 /data
COPY --from=build /usr/local/bin/quadsim /usr/local/bin/quadsim
USER 65532:65532
ENV QUADSIM_ADDR=0.0.0.0:8080 \
    QUADSIM_DATA_DIR=/data \
    QUADSIM_LOG_FORMAT=json
VOLUME ["/data"]
EXPOSE 8080
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1
ENTRYPOINT ["quadsim", "serve"]
