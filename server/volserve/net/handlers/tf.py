"""``tf.*``: transfer-function presets and samples, computed by the server's TF model (no voxels)."""

from __future__ import annotations

from ...tf import PRESETS
from ..session import Session
from . import method


@method("tf.presets", params="scene.json#/$defs/presets_params", result="scene.json#/$defs/presets_result")
async def tf_presets(session: Session, params: dict) -> dict:
    return {"presets": [p.to_json() for p in PRESETS.values()]}
