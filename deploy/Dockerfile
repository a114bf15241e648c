# volserve render server: headless EGL (Mesa llvmpipe, or the NVIDIA driver's EGL when run
# with the NVIDIA container toolkit), PoCL for OpenCL on CPU-only hosts.
FROM debian:12-slim
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        python3 python3-venv libegl1 libegl-mesa0 libgl1-mesa-dri pocl-opencl-icd ocl-icd-libopencl1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/volserve
COPY pyproject.toml README.md ./
COPY server server
COPY client client
COPY shaders shaders
COPY proto proto
RUN python3 -m venv /opt/venv && /opt/venv/bin/pip install --no-cache-dir -e .
ENV PATH=/opt/venv/bin:$PATH
VOLUME ["/data", "/state"]
EXPOSE 8765
HEALTHCHECK CMD python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8765/healthz')"
ENTRYPOINT ["volserve", "serve", "--host", "0.0.0.0", "--port", "8765", "--data-dir", "/data", "--state-dir", "/state"]
