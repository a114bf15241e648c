"""Volumes: the data model, readers for the formats users hold, synthetic datasets."""

from .model import Volume, VolumeError

__all__ = ["Volume", "VolumeError"]
