# docker compose up --build   (set STRIPESCAN_TOKEN first: export STRIPESCAN_TOKEN=...)
services:
  stripescan:
    build: .
    image: stripescan:latest
    command: ["stripescan", "serve", "--host", "0.0.0.0", "--port", "8000", "--viser-port", "8080"]
    environment:
      STRIPESCAN_TOKEN: ${STRIPESCAN_TOKEN:?set STRIPESCAN_TOKEN to the workstation's secret}
      # The names operators reach it by, a JSON list: export STRIPESCAN_ALLOWED_HOSTS='["scanner.lab"]'
      STRIPESCAN_ALLOWED_HOSTS: ${STRIPESCAN_ALLOWED_HOSTS:-[]}
      STRIPESCAN_DATA_DIR: /data
      # A lab's shared history on PostgreSQL (docs/deployment.md); the files stay in /data:
      # STRIPESCAN_DATABASE_URL: postgresql+psycopg://stripescan@db.lab/stripescan
      # STRIPESCAN_STATION: line-1
      # A real camera and stage (docs/hardware.md), with devices: and group_add: below:
      # STRIPESCAN_RIG: v4l2_grbl
      # STRIPESCAN_CAMERA_DEVICE: /dev/video0
      # STRIPESCAN_SERIAL_PORT: /dev/ttyUSB0
      # STRIPESCAN_CALIBRATION_PATH: /data/calibration.json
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
    # A real V4L2 camera and GRBL stage: pass the devices in, and give the container's
    # user (uid 1000) the host groups that own them (ls -l /dev/video0 /dev/ttyUSB0).
    # devices:
    #   - /dev/video0:/dev/video0
    #   - /dev/ttyUSB0:/dev/ttyUSB0
    # group_add:
    #   - video
    #   - dialout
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
