"""RBF image warps: kernels, solving, and evaluating a warp field fast."""

from .field import DEFAULT_STEP, coarse_grid, dense_maps, fast_field_at, fast_maps, jacobian_min
from .rbf import KERNELS, RBFWarp, WarpError

__all__ = ["DEFAULT_STEP", "KERNELS", "RBFWarp", "WarpError", "coarse_grid", "dense_maps", "fast_field_at",
           "fast_maps", "jacobian_min"]
