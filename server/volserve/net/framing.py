"""Binary websocket framing: re-exported from :mod:`volserve_proto.framing` (one implementation)."""

from volserve_proto.framing import MAX_HEADER_BYTES, pack_binary, unpack_binary  # noqa: F401

__all__ = ["MAX_HEADER_BYTES", "pack_binary", "unpack_binary"]
