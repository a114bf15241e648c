"""The gateway's volume specs as the worker reads them: ``{path, options?}``, ``{synthetic}``, ``{raw}``.

A ``{path}`` spec of an uploaded file (net/uploads.py) carries ``options`` for
:func:`~volserve.volume.readers.open_volume`: the layout of a headerless raw file and a
spacing that overrides the file's. Here, not in render/engine.py, so that engines without
GL (tests/fake_engine.py) read specs the same way.
"""

from __future__ import annotations

from typing import Any


def open_options(spec: dict) -> dict[str, Any]:
    """``open_volume`` keyword options of a ``{path, options}`` spec (lists become tuples)."""
    opts = dict(spec.get("options") or {})
    for k in ("dims", "spacing"):
        if k in opts:
            opts[k] = tuple(opts[k])
    return opts
