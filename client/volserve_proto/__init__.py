"""The volserve protocol pieces the server and the Python client share.

* :mod:`.errors` — the :class:`~.errors.RpcError` tree, one class per JSON-RPC code, and
  :func:`~.errors.from_wire`;
* :mod:`.framing` — binary messages (4-byte length, JSON header, payload);
* :mod:`.jsonrpc` — strict JSON, compact dumps, message builders, the method names;
* :mod:`.schemas`, :mod:`.validation` — the JSON Schemas and params validation, usable only
  where jsonschema and the ``proto/`` folder are present (a source checkout, the server).

Importing this package (or any module above) imports nothing beyond the standard library:
no numpy, no jsonschema, no GL.
"""
