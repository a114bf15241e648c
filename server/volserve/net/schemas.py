"""The protocol's JSON Schemas: re-exported from :mod:`volserve_proto.schemas` (one loader, one cache)."""

from volserve_proto.schemas import (BASE_URI, absolute, proto_dir, registry, schema_at, schema_files,  # noqa: F401
                                    validator)

__all__ = ["BASE_URI", "absolute", "proto_dir", "registry", "schema_at", "schema_files", "validator"]
