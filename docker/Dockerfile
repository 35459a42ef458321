# syntax=docker/dockerfile:1
#
# The omomo image: the `omomo` binary, the shipped model (models/default) and
# the web app, on Debian slim, running as the unprivileged user `omomo`.
#
# Build from the repository root (the context must be the root, not docker/):
#
#   docker build -f docker/Dockerfile -t omomo .
#
# One image serves every role: `serve` (API, the default command) and
# `worker` (job runner); see docker/README.md and docker/compose.yaml.

# --- web: three.js for the web app ------------------------------------------
# package.json: `three` is the only dependency, `playwright-core` (the browser
# test) a devDependency, so --omit=dev installs three alone.
FROM node:20-bookworm-slim AS web
WORKDIR /src
COPY web/package.json web/package-lock.json web/.npmrc web/
RUN --mount=type=cache,target=/root/.npm \
    npm ci --prefix web --omit=dev --ignore-scripts --no-audit --no-fund \
 && test -f web/node_modules/three/build/three.module.js

# --- build: the release binary ------------------------------------------------
# Keep this tag equal to the channel in rust-toolchain.toml (1.95.0), or
# rustup downloads that toolchain at the first cargo call.
FROM rust:1.95.0-bookworm AS build
# cmake: aws-lc-sys (rustls' crypto provider, pulled in by the S3 client) may
# need it to build its C code; the rest of the C code builds with gcc alone.
RUN apt-get update \
 && apt-get install -y --no-install-recommends cmake \
 && rm -rf /var/lib/apt/lists/*
# rust-toolchain.toml asks for rustfmt and clippy; the image ships the minimal
# profile. Installing them here keeps that download in a cached layer.
RUN rustup component add rustfmt clippy
WORKDIR /app
# The whole workspace, less what .dockerignore leaves out (target/, node_modules,
# the fuzz crates, which are separate workspaces, .git, docker/).
COPY . .
# The registry and target/ live in cache mounts, so a rebuild after a source
# change recompiles only the changed crates. A cache mount is not part of the
# image: the binary is copied out of it within the same RUN.
RUN --mount=type=cache,target=/usr/local/cargo/registry,sharing=locked \
    --mount=type=cache,target=/usr/local/cargo/git,sharing=locked \
    --mount=type=cache,target=/app/target,sharing=locked \
    cargo build --release --locked --bin omomo \
 && install -D -m 0755 target/release/omomo /out/omomo

# --- runtime -----------------------------------------------------------------
FROM debian:bookworm-slim AS runtime
# ca-certificates: the system roots for TLS to S3 (HTTPS endpoints).
# tini: PID 1 that forwards SIGTERM/SIGINT to omomo (which shuts down
# gracefully on SIGTERM) and reaps zombies, for every subcommand.
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates tini \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 omomo \
 && useradd --system --uid 10001 --gid omomo --home-dir /var/lib/omomo \
        --no-create-home --shell /usr/sbin/nologin omomo \
 && mkdir -p /opt/omomo/bin /opt/omomo/models /opt/omomo/web /var/lib/omomo \
 && chown omomo:omomo /var/lib/omomo

COPY --from=build /out/omomo /opt/omomo/bin/omomo
COPY models/default /opt/omomo/models/default
COPY web/app /opt/omomo/web/app
COPY --from=web /src/web/node_modules/three /opt/omomo/web/node_modules/three

# The working directory is /opt/omomo, so `models/default` and `web/` are also
# found the way a checkout finds them, whatever the variables below say.
WORKDIR /opt/omomo
ENV PATH=/opt/omomo/bin:$PATH \
    OMOMO_MODEL_DIR=/opt/omomo/models/default \
    OMOMO_WEB_DIR=/opt/omomo/web \
    OMOMO_DATA_DIR=/var/lib/omomo \
    OMOMO_ADDR=0.0.0.0:8080

USER omomo
# The SQLite database and local files when no --queue/--storage is given
# (single-node mode); scratch space otherwise.
VOLUME /var/lib/omomo
EXPOSE 8080

# `omomo healthcheck [URL]` exits 0 when GET URL answers 200 (the image has no
# curl). The default URL is the API's http://127.0.0.1:8080/healthz; a worker
# container overrides it with http://127.0.0.1:8081/healthz (compose.yaml).
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
    CMD ["/opt/omomo/bin/omomo", "healthcheck"]

# `--dev` is refused on a non-loopback address, so the image always runs with
# tokens: create one with `omomo token create` (docker/README.md).
ENTRYPOINT ["/usr/bin/tini", "--", "/opt/omomo/bin/omomo"]
CMD ["serve"]
