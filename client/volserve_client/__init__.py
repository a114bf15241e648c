"""Python client of volserve: ``AsyncClient`` (asyncio) and ``Client`` (blocking).

Installs with websockets and numpy only (``pip install ./client``; ``[images]`` adds Pillow to
decode JPEG/PNG frames). Errors from the server are raised as the classes of
:mod:`volserve_proto.errors` (``InvalidParams``, ``UnknownId``, ...), re-exported here; the
server raises the very same classes.
"""

from volserve_proto.errors import (BadVolume, FileNotFound, InternalError, InvalidParams, InvalidRequest,
                                   LimitExceeded, MethodNotFound, ParseError, PathOutsideDataDir, RenderFailed,
                                   RpcError, UnknownId, UploadError)

from .client import (AsyncClient, ConnectError, Datasets, Hello, Histogram, Job, JobEvent, JobProgress, JobResult,
                     JobWatch, Preset, Renderer, Scene, SceneVersion, Subscription, TfSample, Volume, VolumeInfo)
from .frames import Frame
from .sync import Client, SyncJobWatch, SyncSubscription

__all__ = [
    "AsyncClient", "BadVolume", "Client", "ConnectError", "Datasets", "FileNotFound", "Frame", "Hello", "Histogram",
    "InternalError", "InvalidParams", "InvalidRequest", "Job", "JobEvent", "JobProgress", "JobResult", "JobWatch",
    "LimitExceeded", "MethodNotFound", "ParseError",
    "PathOutsideDataDir", "Preset", "RenderFailed", "Renderer", "RpcError", "Scene", "SceneVersion", "Subscription",
    "SyncJobWatch", "SyncSubscription", "TfSample", "UnknownId", "UploadError", "Volume", "VolumeInfo",
]
