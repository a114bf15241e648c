"""The one process-wide version counter.

Volumes and scene parts draw their versions from it, so a version number names exactly
one state of one thing in this process and resource keys can hold several versions
without two of them ever colliding.
"""

from __future__ import annotations

import itertools

_counter = itertools.count(1)


def next_version() -> int:
    return next(_counter)
