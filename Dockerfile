# stripescan workstation: API, operator UI and 3D view (through /viewer) on 8000, runs under /data.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# Kept from the image that had torch: ldd finds no need of libgomp or glib in the
# venv's OpenCV and SciPy wheels (they bundle their libraries), so these two may go
# once an image built without them passes its smoke test.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app

# Serving only: no extras (no torch, Dask or matplotlib; docs/benchmarks.md gives the
# size), every distribution pinned by constraints.txt (examples/constraints.py).
COPY pyproject.toml setup.py MANIFEST.in README.md constraints.txt ./
COPY backend ./backend
COPY frontend ./frontend
COPY models ./models
COPY sample_parts ./sample_parts
# Not editable: the wheel carries frontend/, models/ and sample_parts/ as package data
# (setup.py), so the source copy is removed once installed.
RUN pip install -c constraints.txt . && rm -rf /app/*

RUN useradd --create-home --uid 1000 stripescan \
    && mkdir -p /data && chown stripescan:stripescan /data
USER stripescan

ENV STRIPESCAN_DATA_DIR=/data
VOLUME ["/data"]
# The viser server behind /viewer listens on the container's loopback (8080): not exposed.
EXPOSE 8000

# HEALTHCHECK is a Docker image format instruction: podman and buildah build OCI
# images by default and drop it; build with `--format docker` to keep it.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4).status == 200 else 1)"]

# STRIPESCAN_TOKEN must be set: serving on 0.0.0.0 without it is refused.
CMD ["stripescan", "serve", "--host", "0.0.0.0"]
