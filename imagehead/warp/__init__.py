"""RBF image warps: kernels, solving, and evaluating a warp field fast."""

from .field import DEFAULT_STEP, FastField, Window, dense_maps, jacobian_min
from .rbf import KERNELS, RBFWarp, WarpError

__all__ = ["DEFAULT_STEP", "FastField", "KERNELS", "RBFWarp", "WarpError", "Window", "dense_maps", "jacobian_min"]
