"""Python client of volserve: ``AsyncClient`` (asyncio) and ``Client`` (blocking).

Errors from the server are raised as the classes of :mod:`volserve.net.errors`
(``InvalidParams``, ``UnknownId``, ...), re-exported here.
"""

from volserve.net.errors import (BadVolume, FileNotFound, InternalError, InvalidParams, InvalidRequest,
                                 LimitExceeded, MethodNotFound, ParseError, PathOutsideDataDir, RenderFailed,
                                 RpcError, UnknownId, UploadError)

from .client import (AsyncClient, ConnectError, Datasets, Hello, Histogram, Preset, Scene, SceneVersion,
                     Subscription, Volume, VolumeInfo)
from .frames import Frame
from .sync import Client, SyncSubscription

__all__ = [
    "AsyncClient", "BadVolume", "Client", "ConnectError", "Datasets", "FileNotFound", "Frame", "Hello", "Histogram",
    "InternalError", "InvalidParams", "InvalidRequest", "LimitExceeded", "MethodNotFound", "ParseError",
    "PathOutsideDataDir", "Preset", "RenderFailed", "RpcError", "Scene", "SceneVersion", "Subscription",
    "SyncSubscription", "UnknownId", "UploadError", "Volume", "VolumeInfo",
]
