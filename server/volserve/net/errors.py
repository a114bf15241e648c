"""The protocol's error classes: re-exported from :mod:`volserve_proto.errors` (one implementation).

The server and the thin client raise and catch the very same classes, so
``volserve.net.errors.UnknownId is volserve_proto.errors.UnknownId``.
"""

from volserve_proto.errors import *  # noqa: F401,F403
from volserve_proto.errors import __all__  # noqa: F401
