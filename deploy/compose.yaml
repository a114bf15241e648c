# docker compose up: the server on :8765 with ./datasets read-only and a named state volume.
# The token comes from a secret file (not the command line, not the image):
#   openssl rand -hex 32 > volserve-token && chmod 600 volserve-token
# Browsers may open the websocket from loopback origins and by IP address; for a host name
# set VOLSERVE_ALLOW_ORIGINS=https://viz.example.org (comma-separated), see deploy/SECURITY.md.
services:
  volserve:
    build: {context: .., dockerfile: deploy/Dockerfile}
    ports: ["8765:8765"]
    volumes:
      - ../../shared/datasets:/data:ro
      - volserve-state:/state
    environment:
      VOLSERVE_TOKEN_FILE: /run/secrets/volserve_token
      VOLSERVE_ALLOW_ORIGINS: ${VOLSERVE_ALLOW_ORIGINS:-}
    secrets: [volserve_token]
    restart: unless-stopped
    # On an NVIDIA host uncomment to render on the GPU through the driver's EGL:
    # deploy: {resources: {reservations: {devices: [{driver: nvidia, count: 1, capabilities: [gpu, graphics]}]}}}
secrets:
  volserve_token:
    file: ./volserve-token
volumes:
  volserve-state: {}
