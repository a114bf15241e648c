"""One module per file format; :mod:`volserve.volume.readers` dispatches between them.

Every reader returns a :class:`~volserve.volume.model.Volume` whose array is
C-order (Z, Y, X), native byte order, of a supported dtype, and raises
:class:`~volserve.volume.model.VolumeError` naming the file for any bad input.
"""
