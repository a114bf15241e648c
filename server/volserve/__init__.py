"""volserve: remote volume rendering service (see DESIGN.md in the shared folder)."""

__version__ = "0.1.0"
PROTOCOL_VERSION = "1.0"
