# hybrid-planner service image: the same install and start as `make serve`, caches warmed at build time.
#
# Not built on the development machine (it has no Docker engine); checked with hadolint and by
# tests/test_docker.py. Build from the repository root (.dockerignore keeps .venv, .git and the
# caches out of the build context):
#   docker build -f docker/Dockerfile -t hybrid-planner .
#   docker run -e HYBRID_PLANNER_TOKEN=... -p 8000:8000 -p 8080:8080 hybrid-planner
#
# Differences from `make serve`, both forced by running in a container:
# - it listens on 0.0.0.0 (127.0.0.1 would not be reachable from outside the container), so the
#   service requires HYBRID_PLANNER_TOKEN (it refuses to start without one off loopback);
# - the viewer is then view-only (viser has no authentication). Browsers on another host name than
#   localhost need their origin in HYBRID_PLANNER_CORS_ORIGINS (e.g. '["http://robot-pc:8080"]').
#
# Two stages: the first installs the virtual environment (pip and its caches stay there); the
# runtime stage holds only the venv, the source and the warmed caches. Every dependency installs
# from a prebuilt wheel (no compiler), so the first stage saves pip's caches, not a toolchain.

FROM python:3.11-slim-bookworm AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY planner ./planner
COPY server ./server
COPY cli ./cli
COPY benchmarks ./benchmarks
COPY robots ./robots
COPY static ./static
# Same as the Makefile's install target, without the test extras (editable: the source stays in /app).
RUN python -m venv /opt/venv \
 && /opt/venv/bin/pip install --no-cache-dir -q -e .

FROM python:3.11-slim-bookworm AS runtime
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    HOME=/home/planner \
    HYBRID_PLANNER_DATA_DIR=/var/lib/hybrid-planner \
    NUMBA_CACHE_DIR=/var/cache/hybrid-planner/numba
RUN useradd --create-home --uid 10001 --user-group planner \
 && mkdir -p /var/lib/hybrid-planner /var/cache/hybrid-planner/numba \
 && chown -R planner:planner /var/lib/hybrid-planner /var/cache/hybrid-planner
COPY --from=build /opt/venv /opt/venv
COPY --from=build /app /app
WORKDIR /app
USER 10001:10001
# Warm every cache into the image: the default database (HYBRID_PLANNER_DATA_DIR) and, by one start
# and stop of the service's runtime (database, compiled kernels, planner warm-up), numba's on-disk
# kernels (NUMBA_CACHE_DIR). A container then starts in seconds. numba recompiles a kernel whose
# cache was made for another CPU model, so on a different host the first start compiles again.
RUN hybrid-planner db build --quiet \
 && python -c "from server.runtime import warm_caches; warm_caches()"
EXPOSE 8000 8080
# The slim image has no curl: the health check is Python's own HTTP client.
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
  CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
CMD ["hybrid-planner", "serve", "--host", "0.0.0.0", "--port", "8000", "--viewer-port", "8080"]
