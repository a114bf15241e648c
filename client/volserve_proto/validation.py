"""Params validation against the protocol's JSON Schemas, and the error paths both sides report.

:func:`pointer` and :func:`describe` turn a jsonschema error into the ``data.path`` and the
message of an :class:`~.errors.InvalidParams`; the server's dispatcher uses them too, so a
client that validates before sending reports exactly what the server would.

Optional on the client: :func:`available` is true only where jsonschema and referencing are
importable *and* the schema files are found (a source checkout, or ``VOLSERVE_PROTO_DIR``).
The thin install has neither and leaves validation to the server. Nothing here imports
jsonschema at module level.
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING, Any, Mapping

from . import schemas
from .errors import InvalidParams

if TYPE_CHECKING:
    from jsonschema import ValidationError

__all__ = ["available", "validate_params", "pointer", "describe"]


def available() -> bool:
    """Whether :func:`validate_params` can run here (jsonschema, referencing and the schema files)."""
    if importlib.util.find_spec("jsonschema") is None or importlib.util.find_spec("referencing") is None:
        return False
    return any((schemas.proto_dir() / "schemas").glob("*.json"))


def validate_params(method: str, params: Any, params_schemas: Mapping[str, str]) -> Any:
    """Check ``params`` of ``method`` against its schema; returns them unchanged.

    ``params_schemas`` maps method names to params schema references: the server's method
    table as ``server.hello`` lists it (``capabilities.methods``), so no copy of the table
    lives here. A method it does not name is left to the server.

    Raises:
        InvalidParams: ``data.path`` is the first error by jsonschema's ``best_match``.
        RuntimeError: validation is not :func:`available` here.
    """
    ref = params_schemas.get(method)
    if ref is None:
        return params
    try:
        from jsonschema.exceptions import best_match
    except ImportError as e:
        raise RuntimeError(f"params validation needs jsonschema ({e}); connect with validate=False") from None
    err = best_match(schemas.validator(ref).iter_errors(params))
    if err is not None:
        raise InvalidParams(describe(err, "/params"), path=pointer(err, "/params"), reason=str(err.validator))
    return params


def _escape(token: Any) -> str:
    return str(token).replace("~", "~0").replace("/", "~1")


def pointer(err: "ValidationError", prefix: str) -> str:
    """RFC 6901 pointer of the offending field, from the message root.

    For ``required`` and ``additionalProperties`` errors jsonschema points at the parent
    object; we go one step further, to the missing or unexpected key, because that is
    what a person has to fix.
    """
    parts = [_escape(p) for p in err.absolute_path]
    inst = err.instance
    if err.validator == "required" and isinstance(inst, dict):
        missing = [k for k in err.validator_value if k not in inst]
        if missing:
            parts.append(_escape(missing[0]))
    elif err.validator == "dependentRequired" and isinstance(inst, dict):
        # The field that needs another one is what the sender added by mistake (or half-way).
        needy = [k for k, needs in err.validator_value.items() if k in inst and any(n not in inst for n in needs)]
        if needy:
            parts.append(_escape(needy[0]))
    elif err.validator == "additionalProperties" and isinstance(inst, dict) and err.validator_value is False:
        props = err.schema.get("properties", {}) if isinstance(err.schema, dict) else {}
        extra = [k for k in inst if k not in props]
        if extra:
            parts.append(_escape(extra[0]))
    return prefix + "".join("/" + p for p in parts)


def describe(err: "ValidationError", prefix: str) -> str:
    """``"<pointer>: <what is wrong>"``, bounded in length, for the error's message."""
    where = pointer(err, prefix) or "message"
    text = err.message
    if len(text) > 240:  # messages quote the instance; a huge instance must not become a huge error
        text = text[:240] + "..."
    if err.validator in ("oneOf", "anyOf") and isinstance(err.schema, dict) and err.schema.get("description"):
        # "{...} is not valid under any of the given schemas" says nothing; the schema's prose does.
        text = str(err.schema["description"])
    return f"{where}: {text}"
