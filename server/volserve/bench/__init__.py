"""Benchmarks: speed against error (``volserve bench render``) and service load (``volserve bench serve``)."""
