"""The protocol's JSON Schemas (proto/schemas/*.json) loaded once into a referencing.Registry.

The files are the contract; this module only finds them, checks them against the
2020-12 metaschema, and hands out cached validators by reference (``"render.json#/$defs/params"``).
``VOLSERVE_PROTO_DIR`` points elsewhere (an installed copy, a newer draft of the protocol).

jsonschema and referencing are imported on first use, not with this module: the thin
client (``pip install ./client``) has neither, nor the schema files, and never calls these
functions (:func:`volserve_proto.validation.available` says whether it can).
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from jsonschema import Draft202012Validator
    from referencing import Registry

#: Base URI of every schema ``$id``; ``.invalid`` is reserved, so nothing ever tries to fetch it.
BASE_URI = "https://volserve.invalid/proto/v1/"


def proto_dir() -> Path:
    """Folder holding ``schemas/``, ``vectors/`` and ``asyncapi.yaml``."""
    env = os.environ.get("VOLSERVE_PROTO_DIR")
    if env:
        return Path(env)
    # client/volserve_proto/schemas.py -> repository root / proto (a source checkout;
    # an installed copy has no proto/ beside it and needs VOLSERVE_PROTO_DIR)
    return Path(__file__).resolve().parents[2] / "proto"


@lru_cache(maxsize=1)
def _load() -> tuple["Registry", dict[str, dict]]:
    from jsonschema import Draft202012Validator
    from referencing import Registry, Resource
    from referencing.jsonschema import DRAFT202012

    folder = proto_dir() / "schemas"
    files = sorted(folder.glob("*.json"))
    if not files:
        raise RuntimeError(f"no protocol schemas in {folder}; set VOLSERVE_PROTO_DIR")
    docs: dict[str, dict] = {}
    registry = Registry()
    for f in files:
        doc = json.loads(f.read_text())
        Draft202012Validator.check_schema(doc)  # a broken contract should fail at start-up, not per message
        uri = doc.get("$id")
        if uri != BASE_URI + f.name:
            raise RuntimeError(f"{f}: $id must be {BASE_URI + f.name!r}, got {uri!r}")
        docs[f.name] = doc
        registry = registry.with_resource(uri, Resource.from_contents(doc, default_specification=DRAFT202012))
    return registry.crawl(), docs


def registry() -> "Registry":
    """The registry holding every schema file by its ``$id``."""
    return _load()[0]


def schema_files() -> dict[str, dict]:
    """Loaded schema documents by file name."""
    return dict(_load()[1])


def absolute(ref: str) -> str:
    """``"scene.json#/$defs/camera"`` -> the absolute URI used in the registry."""
    return ref if ref.startswith("https://") else BASE_URI + ref


@lru_cache(maxsize=None)
def validator(ref: str) -> "Draft202012Validator":
    """A validator for the schema at ``ref`` (relative to :data:`BASE_URI`, with a fragment)."""
    from jsonschema import Draft202012Validator

    reg = registry()
    uri = absolute(ref)
    # A $ref-only wrapper keeps the base URI of the target file, so relative $refs inside
    # it (``envelope.json#/...``) resolve the way the files are written.
    return Draft202012Validator({"$ref": uri}, registry=reg)


def schema_at(ref: str) -> Any:
    """The raw schema object at ``ref`` (for documentation and tests)."""
    return registry().resolver().lookup(absolute(ref)).contents
