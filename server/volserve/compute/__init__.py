"""Volume-space compute on OpenCL: the process's context and derived fields (histogram, bricks, gradients, empty space)."""

from .context import ComputeContext, ComputeError, cl_context
from .fields import empty_space_map, gradient_field, histogram, index_real, minmax_bricks

__all__ = [
    "ComputeContext", "ComputeError", "cl_context", "empty_space_map", "gradient_field", "histogram",
    "index_real", "minmax_bricks",
]
