"""2D frames: bidirectional RBF morphing between viseme images (thesis 6.2, eq. 6.2).

At time t between targets i and i+1, image I_i is warped from its geometry
G_i onto the frame's geometry G(t), image I_{i+1} from G_{i+1} onto G(t), and
the two are blended: ``(1 - alpha) I'_i + alpha I'_{i+1}``.

Two deliberate refinements of eq. 6.2, both measured on the sample face:

- alpha is how far the frame's *geometry* has gone from G_i towards G_{i+1}
  (the projection of b(t) onto the segment b_i -> b_{i+1} in shape space),
  not the elapsed share of time. The two are the same for a trajectory that
  moves linearly between its targets, but a dominance trajectory does not:
  at a bilabial it stays closed while time-alpha still gives the open
  neighbour a large weight, and that image, crushed onto closed lips by the
  warp, shows as a ghost mouth.
- Each image is warped from its geometry *in the shape model*
  (``reconstruct(project(G_i))``), which differs from the labelled points by
  the variance the model drops (about 1 px on the sample face). A frame
  whose parameters equal a viseme's then reproduces that viseme's image
  exactly.
"""

import logging
import warnings

import cv2
import numpy as np

from ..errors import InputError
from ..warp import DEFAULT_STEP, RBFWarp, fast_maps, jacobian_min

__all__ = ["FrameRenderer", "FoldWarning", "blend_weight", "output_size"]

log = logging.getLogger("imagehead")


_INVISIBLE = 0.5 / 255


def blend_weight(params, first, second):
    """How far `params` lies from `first` towards `second` in shape space, clipped to [0, 1].

    The projection of b(t) - b_i onto b_{i+1} - b_i; 0 when the targets
    coincide.
    """
    step = np.asarray(second, dtype=np.float64) - first
    length2 = float(step @ step)
    if length2 == 0.0:
        return 0.0
    return float(np.clip((np.asarray(params) - first) @ step / length2, 0.0, 1.0))


class FoldWarning(UserWarning):
    """A warp folds the image over itself: the frame may show a tear."""


def output_size(size, width, height, *, even=False):
    """Resolve ``--size`` against the images' own size, keeping the aspect ratio.

    Parameters
    ----------
    size : None, int, (int, int) or str
        None: the images' size. An int or 'W': that width. 'WxH' or (W, H):
        at most that box, aspect kept.
    width, height : int
        The viseme images' size.
    even : bool
        Round both sides to even numbers (H.264 in yuv420p needs them).

    Returns
    -------
    (width, height) : tuple of int

    Raises
    ------
    InputError
        If a side is not a positive integer.
    """
    if size is None:
        w, h = width, height
    else:
        if isinstance(size, str):
            parts = size.lower().split("x")
            try:
                values = [int(p) for p in parts]
            except ValueError:
                raise InputError(f"size {size!r} must be WIDTH or WIDTHxHEIGHT in pixels") from None
        else:
            values = list(np.atleast_1d(size))
        if len(values) not in (1, 2) or any(int(v) != v or v <= 0 for v in values):
            raise InputError(f"size {size!r} must be positive whole pixels: WIDTH or WIDTHxHEIGHT")
        scale = values[0] / width if len(values) == 1 else min(values[0] / width, values[1] / height)
        w, h = max(1, round(width * scale)), max(1, round(height * scale))
    if even:
        w, h = max(2, w + (w % 2)), max(2, h + (h % 2))
    return int(w), int(h)


class FrameRenderer:
    """Renders the frames of a Track from a viseme set's images.

    Parameters
    ----------
    visemes : VisemeSet
    size : (int, int), optional
        Output (width, height); default: the images' size. Images and
        landmarks are scaled once, so every warp runs at the output size.
    kernel : str
        RBF kernel (see :data:`imagehead.warp.KERNELS`).
    step : int
        Coarse-grid spacing of the fast warp field, in output pixels.
    check_folds : bool
        Warn (:class:`FoldWarning`) when a warp would fold the image.
    """

    def __init__(self, visemes, model, *, size=None, kernel="tps", step=DEFAULT_STEP, check_folds=True):
        self.width, self.height = size or (visemes.width, visemes.height)
        self.scale = np.array([self.width / visemes.width, self.height / visemes.height])
        self.kernel, self.step, self.check_folds = kernel, step, check_folds
        self.labels = visemes.labels
        self.model = model
        # Landmarks are in pixel-edge coordinates (0 = the left edge of the
        # first pixel); cv2.remap addresses pixel centres.
        self.geometries = {label: self.to_pixels(model.reconstruct(model.project(visemes.geometry(label))))
                           for label in visemes.labels}
        self._visemes = visemes
        self._images = {}
        self._warned = set()

    def to_pixels(self, geometry):
        """Landmark coordinates of the viseme images -> output pixel-centre coordinates."""
        return geometry * self.scale - 0.5

    def image(self, label):
        """The viseme image at the output size: uint8 RGB, or float32 for deep images."""
        if label not in self._images:
            pixels = self._visemes.image(label)
            if (self.width, self.height) != (self._visemes.width, self._visemes.height):
                shrink = self.width < self._visemes.width
                pixels = cv2.resize(pixels, (self.width, self.height),
                                    interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC)
            if self._visemes.bits(label) <= 8:
                pixels = np.round(np.clip(pixels, 0, 1) * 255).astype(np.uint8)
            self._images[label] = np.ascontiguousarray(pixels)
        return self._images[label]

    def warp_image(self, label, geometry, *, frame=None, pair=None):
        """Warp viseme `label`'s image so its landmarks land on `geometry` (output pixel-centre coordinates)."""
        source = self.geometries[label]
        image = self.image(label)
        if np.array_equal(source, geometry):
            return image
        # The backward map: for each output pixel, where to read in the source.
        warp = RBFWarp.from_estimate(geometry, source, kernel=self.kernel)
        field, coarse = fast_maps(warp, self.width, self.height, step=self.step, exact_at=geometry)
        if self.check_folds:
            det = jacobian_min(coarse, self.width, self.height, self.step)
            key = pair or (label,)
            if det <= 0 and key not in self._warned:
                self._warned.add(key)
                where = f"frame {frame}" if frame is not None else "a frame"
                between = f" (between visemes {pair[0]!r} and {pair[1]!r})" if pair else ""
                warnings.warn(FoldWarning(
                    f"{where}{between}: warping viseme {label!r} onto the frame's geometry folds the image "
                    f"(smallest Jacobian {det:.2f}); that pair's landmarks move too far apart"), stacklevel=2)
        return cv2.remap(image, field, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def frame(self, track, index):
        """Render frame `index` of `track` (thesis eq. 6.2, alpha from geometry)."""
        t = track.times[index]
        targets = track.targets
        geometry = self.to_pixels(track.geometry(index))
        i = int(np.clip(np.searchsorted(targets.times, t, side="right") - 1, 0, len(targets) - 2))
        first, second = targets.labels[i], targets.labels[i + 1]
        if first == second:
            return self.warp_image(first, geometry, frame=index)
        alpha = blend_weight(track.params[index], targets.params[i], targets.params[i + 1])
        # A weight under half a grey level cannot show in 8 bits: skip that warp.
        if alpha < _INVISIBLE:
            return self.warp_image(first, geometry, frame=index, pair=(first, second))
        if alpha > 1 - _INVISIBLE:
            return self.warp_image(second, geometry, frame=index, pair=(first, second))
        a = self.warp_image(first, geometry, frame=index, pair=(first, second))
        b = self.warp_image(second, geometry, frame=index, pair=(first, second))
        if a.dtype == np.uint8:
            return cv2.addWeighted(a, 1.0 - alpha, b, alpha, 0.0)
        return (1.0 - alpha) * a + alpha * b

    def frames(self, track):
        """Yield every frame of `track` in order."""
        for index in range(len(track)):
            yield self.frame(track, index)
