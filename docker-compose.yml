# docker compose up --build   (set STRIPESCAN_TOKEN first: export STRIPESCAN_TOKEN=...)
services:
  stripescan:
    build: .
    image: stripescan:latest
    command: ["stripescan", "serve", "--host", "0.0.0.0", "--port", "8000", "--viser-port", "8080"]
    environment:
      STRIPESCAN_TOKEN: ${STRIPESCAN_TOKEN:?set STRIPESCAN_TOKEN to the workstation's secret}
      STRIPESCAN_DATA_DIR: /data
      # One value for both: the workstation's shutdown budget and how long docker waits
      # before it kills (the running scan's end is recorded within it).
      STRIPESCAN_SHUTDOWN_GRACE_S: ${STRIPESCAN_SHUTDOWN_GRACE_S:-30}
    stop_grace_period: ${STRIPESCAN_SHUTDOWN_GRACE_S:-30}s
    ports:
      # One port: the 3D view goes through the workstation's /viewer, with the token;
      # the viser server (8080) listens on the container's loopback only.
      - "8000:8000"
    volumes:
      - stripescan-data:/data
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4).status == 200 else 1)"
      interval: 30s
      timeout: 5s
      start_period: 30s
      retries: 3
    restart: unless-stopped

volumes:
  stripescan-data:
