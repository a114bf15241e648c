# docker compose up: the server on :8765 with ./datasets read-only and a named state volume.
services:
  volserve:
    build: {context: .., dockerfile: deploy/Dockerfile}
    ports: ["8765:8765"]
    volumes:
      - ../../shared/datasets:/data:ro
      - volserve-state:/state
    environment:
      VOLSERVE_TOKEN: ${VOLSERVE_TOKEN:-}
    restart: unless-stopped
    # On an NVIDIA host uncomment to render on the GPU through the driver's EGL:
    # deploy: {resources: {reservations: {devices: [{driver: nvidia, count: 1, capabilities: [gpu, graphics]}]}}}
volumes:
  volserve-state: {}
