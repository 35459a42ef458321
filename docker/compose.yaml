# omomo scaled out: one API node, N workers, one PostgreSQL (queue and
# metadata) and one S3 bucket (MinIO here) for uploads and outputs.
#
#   docker compose -f docker/compose.yaml up -d --build
#   docker compose -f docker/compose.yaml up -d --scale worker=4
#
# The credentials below are DEVELOPMENT DEFAULTS. Change them before this
# runs anywhere but your own machine: set POSTGRES_PASSWORD, MINIO_ROOT_USER
# and MINIO_ROOT_PASSWORD in the environment or in docker/.env (next to this
# file), or edit the defaults here. See docker/README.md.

name: omomo

# Settings shared by the API and the workers. omomo reads OMOMO_* itself; the
# AWS_* variables are the standard ones of the S3 client (object_store).
x-omomo-env: &omomo-env
  OMOMO_DATABASE_URL: postgres://omomo:${POSTGRES_PASSWORD:-omomo-dev-password}@postgres:5432/omomo
  OMOMO_STORAGE_URL: s3://omomo/objects
  AWS_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-omomo}
  AWS_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:-omomo-dev-password}
  AWS_REGION: us-east-1
  # MinIO: a custom endpoint over plain HTTP, path-style bucket addressing.
  # For AWS S3 itself drop these three and set the real region and keys.
  AWS_ENDPOINT: http://minio:9000
  AWS_ALLOW_HTTP: "true"
  AWS_VIRTUAL_HOSTED_STYLE_REQUEST: "false"
  RUST_LOG: ${RUST_LOG:-info}

# What the API and the workers have in common: one image, built once from the
# repository root, started after PostgreSQL is ready and the bucket exists.
x-omomo: &omomo
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: omomo:local
  environment: *omomo-env
  restart: unless-stopped
  depends_on:
    postgres:
      condition: service_healthy
    minio-init:
      condition: service_completed_successfully

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: omomo
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-omomo-dev-password}
      POSTGRES_DB: omomo
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "omomo", "-d", "omomo"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  minio:
    image: minio/minio
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-omomo}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:-omomo-dev-password}
    volumes:
      - minio-data:/data
    # The console (http://127.0.0.1:9001) is not published; to browse the
    # bucket, uncomment:
    # ports:
    #   - "127.0.0.1:9001:9001"
    healthcheck:
      # The MinIO image has no curl; `mc ready` ships with it.
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  # Creates the bucket once, then exits 0; the API and workers wait for that.
  minio-init:
    image: minio/mc
    depends_on:
      minio:
        condition: service_healthy
    environment:
      # mc reads the alias `local` from MC_HOST_local; no shell needed.
      MC_HOST_local: http://${MINIO_ROOT_USER:-omomo}:${MINIO_ROOT_PASSWORD:-omomo-dev-password}@minio:9000
    command: ["mb", "--ignore-existing", "local/omomo"]
    restart: "no"

  # The API node: accepts uploads and jobs, runs none (--workers 0).
  api:
    <<: *omomo
    command: ["serve", "--addr", "0.0.0.0:8080", "--workers", "0"]
    ports:
      - "8080:8080"
    # The image's HEALTHCHECK (omomo healthcheck → :8080/healthz) applies.

  # Job runners: no published port, no container_name, so they scale:
  #   docker compose -f docker/compose.yaml up -d --scale worker=4
  # Each worker uses all of the host's cores for the model; with several on
  # one machine, set RAYON_NUM_THREADS to cores / workers (docker/README.md).
  worker:
    <<: *omomo
    command:
      - worker
      - --workers
      - "1"
      - --addr
      - 0.0.0.0:8081
      - --model-dir
      - /opt/omomo/models/default
    healthcheck:
      test: ["CMD", "/opt/omomo/bin/omomo", "healthcheck", "http://127.0.0.1:8081/healthz"]
      interval: 15s
      timeout: 5s
      start_period: 30s
      retries: 3
    # Time to hand a running job back (or finish it) after SIGTERM.
    stop_grace_period: 60s

volumes:
  postgres-data:
  minio-data:
