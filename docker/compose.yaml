# Not run on the development machine (no Docker engine). `docker compose -f docker/compose.yaml up`
# runs what `make serve` runs, on 0.0.0.0 inside the container, so a token is required:
#   HYBRID_PLANNER_TOKEN=... docker compose -f docker/compose.yaml up
# The landing page (http://HOST:8000/) embeds the viewer from the same host at the port the
# service reports (8080). Publishing the viewer on another port ("9090:8080") needs that port in
# the page's address, http://HOST:8000/?viewer_port=9090, and its origin in
# HYBRID_PLANNER_CORS_ORIGINS (the viewer checks the browser's Origin).
services:
  hybrid-planner:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: hybrid-planner
    restart: unless-stopped
    environment:
      HYBRID_PLANNER_TOKEN: ${HYBRID_PLANNER_TOKEN:?set HYBRID_PLANNER_TOKEN}
    ports:
      - "8000:8000"   # API, /docs, landing page
      - "8080:8080"   # viser 3D viewer
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
      interval: 30s
      timeout: 5s
      start_period: 120s
      retries: 3
    stop_grace_period: 20s   # SIGTERM: the task stops and the arm holds before the process exits
