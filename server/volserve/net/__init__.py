"""The network side: JSON-RPC protocol core, framing, limits, sessions, scheduler and the asyncio gateway.

``protocol``, ``errors``, ``framing``, ``limits`` and ``schemas`` are sans-I/O and shared with the
Python client; ``session``, ``scheduler`` and ``gateway`` are the server's asyncio layer.
"""
