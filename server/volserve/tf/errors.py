"""TF validation errors, carrying the JSON pointer of the offending field, and the JSON readers that raise them."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any


class TFError(ValueError):
    """A transfer function could not be built from the given values.

    ``path`` is an RFC 6901 JSON pointer relative to the TF object (``""`` is the
    object itself, ``"/points/2/rgba/3"`` one opacity), so the protocol layer can
    prefix it with the TF's own location (e.g. ``/params/tf``) and report it as
    ``data.path`` of a −32602 error.
    """

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(f"{path or '/'}: {message}")
        self.message = message
        self.path = path

    def under(self, prefix: str) -> TFError:
        """The same error seen from an enclosing object whose pointer to this one is ``prefix``."""
        return TFError(self.message, prefix + self.path)


def pointer(path: str, key: str | int) -> str:
    """Append one reference token to a JSON pointer, escaping ``~`` and ``/`` as RFC 6901 §4 requires."""
    token = str(key).replace("~", "~0").replace("/", "~1")
    return f"{path}/{token}"


def number(value: Any, path: str) -> float:
    """A finite JSON number as a float.

    Booleans are refused although Python counts them as ints: ``true`` for an
    opacity is a client bug worth reporting, not the value 1. numpy scalars
    are accepted (``numbers.Real``) for code that builds TFs from arrays.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TFError(f"expected a number, got {type(value).__name__}", path)
    out = float(value)
    if not math.isfinite(out):
        raise TFError("expected a finite number", path)
    return out


def obj(value: Any, path: str) -> Mapping[str, Any]:
    """A JSON object, or a TFError at ``path``."""
    if not isinstance(value, Mapping):
        raise TFError(f"expected an object, got {type(value).__name__}", path)
    return value


def array(value: Any, path: str, length: int | None = None) -> list[Any]:
    """A JSON array (optionally of a fixed length), or a TFError at ``path``; 1D numpy arrays pass too."""
    if getattr(value, "ndim", 1) == 1 and hasattr(value, "tolist") and not isinstance(value, (list, tuple)):
        value = value.tolist()  # numpy: as the JSON parser would have produced it
    if not isinstance(value, (list, tuple)):
        raise TFError(f"expected an array, got {type(value).__name__}", path)
    if length is not None and len(value) != length:
        raise TFError(f"expected {length} items, got {len(value)}", path)
    return list(value)


def only_keys(value: Mapping[str, Any], allowed: Iterable[str], path: str) -> None:
    """Refuse unknown keys: a misspelt ``opactiy_scale`` silently ignored is worse than an error."""
    allowed = set(allowed)
    for key in value:
        if key not in allowed:
            raise TFError(f"unknown key {key!r}; expected one of {sorted(allowed)}", pointer(path, key))
