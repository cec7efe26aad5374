# syntax=docker/dockerfile:1
# muscle-core dashboard for a lab: Panel's `panel serve app` with the lab's hardened
# routes (deploy/lab_serve.py), behind environment variables.
#   docker build -t muscle-core .
#   docker run --rm -p 5006:5006 muscle-core
# Every setting is an ENV below; deploy/entrypoint.py checks them and builds the
# command (print it with: docker run --rm muscle-core --print-command).

ARG PYTHON_IMAGE=python:3.11-slim-bookworm

# ---- build: a virtual environment with the package and the app extra, from the pins
FROM ${PYTHON_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore
RUN python -m venv /opt/venv
WORKDIR /src
# README.md* : the package metadata reads README.md when it exists.
COPY pyproject.toml requirements.lock README.md* ./
COPY src/ src/
RUN /opt/venv/bin/pip install --prefer-binary -c requirements.lock ".[app]" \
 && /opt/venv/bin/pip check

# ---- runtime: no compilers, no sources, a non-root user
FROM ${PYTHON_IMAGE}
# nginx: with more than one process (PANEL_NUM_PROCS > 1, or the default auto: one per
# core given to the container, at most PANEL_MAX_PROCS = 2; for a class, README "A class
# on a 2-core server") the entry point runs that many single-process servers behind it,
# each browser kept on one of them (deploy/lab_supervisor.py). Debian's
# security updates replace the package version, so it is not pinned.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends nginx \
 && rm -rf /var/lib/apt/lists/* /etc/nginx/sites-enabled/default
RUN groupadd --system --gid 10001 muscle \
 && useradd --system --uid 10001 --gid muscle --create-home --home-dir /home/muscle \
      --shell /usr/sbin/nologin muscle
COPY --from=build /opt/venv /opt/venv
WORKDIR /srv/muscle-core
COPY app/ app/
COPY deploy/ deploy/

# A session whose tab is closed is destroyed 10-12 s later (lifetime + sweep): the
# server's memory tracks the sessions alive at once (benchmarks/load, churn). glibc's
# malloc: two arenas for the thread pool, and arrays over 128 kB in their own mappings
# with a fixed threshold, so freed results go back to the system (churn of 200
# sessions, 20 alive at once: 267 MB above a cold server without them, 198 MB with).
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLBACKEND=Agg \
    MPLCONFIGDIR=/tmp/matplotlib \
    PANEL_PORT=5006 \
    PANEL_ADDRESS=0.0.0.0 \
    PANEL_ALLOW_WEBSOCKET_ORIGIN=localhost:5006 \
    PANEL_NUM_PROCS=auto \
    PANEL_MAX_PROCS=2 \
    PANEL_NUM_THREADS=4 \
    PANEL_UNUSED_SESSION_LIFETIME=10000 \
    PANEL_CHECK_UNUSED_SESSIONS=2000 \
    PANEL_KEEP_ALIVE=37000 \
    PANEL_PREFIX= \
    PANEL_USE_XHEADERS=false \
    PANEL_LOG_LEVEL=info \
    PANEL_OAUTH_EXPIRY=1 \
    PANEL_LIVENESS_MAX_LAG=300 \
    MALLOC_ARENA_MAX=2 \
    MALLOC_MMAP_THRESHOLD_=131072 \
    MALLOC_TRIM_THRESHOLD_=131072
# Seconds a new session token may be used to open its session (a duration, not a
# secret: hadolint's DL3064 matches the word TOKEN in the name).
# hadolint ignore=DL3064
ENV PANEL_SESSION_TOKEN_EXPIRATION=300
# Authentication is off unless the container is started with PANEL_BASIC_AUTH and
# PANEL_COOKIE_SECRET (docker run -e / --env-file); they are never baked in here.
# Session tokens are signed with BOKEH_SECRET_KEY if given, else a random key per start.

# The solver's compiled kernels, built into the image: a new container compiled them at
# its first run (24 compilations, 17 s; deploy/warm_numba_cache.py). The directory stays
# the server's to write: numba compiles again on a CPU unlike the build machine's.
ENV NUMBA_CACHE_DIR=/var/cache/muscle-core/numba
RUN python /srv/muscle-core/deploy/warm_numba_cache.py \
 && chown -R 10001:10001 /var/cache/muscle-core

USER 10001:10001
EXPOSE 5006
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
  CMD ["python", "/srv/muscle-core/deploy/healthcheck.py"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["python", "/srv/muscle-core/deploy/entrypoint.py"]
CMD []
