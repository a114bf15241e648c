"""Shared fixtures: paths, the shared datasets, one renderer per test process."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for sub in ("server", "client"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

SHARED = Path(os.environ.get("VOLSERVE_SHARED", ROOT.parent / "shared"))
DATASETS = SHARED / "datasets"
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(scope="session")
def datasets_dir() -> Path:
    if not DATASETS.is_dir():
        pytest.skip(f"shared datasets not found at {DATASETS}")
    return DATASETS


@pytest.fixture(scope="session")
def renderer():
    from volserve.render.renderer import Renderer
    return Renderer()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
