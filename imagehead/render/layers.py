"""The layers of a 2D frame: the still base, the moving face, the lips, the mouth interior.

Eq. 6.2 cross-fades whole warped images, and a cross-fade of two photographs
shows both wherever they differ: the neck and shirt of one image over the
other's, two sets of teeth in a half-open mouth, teeth stretched by the warp
that opens the lips. Thesis 3.2.3 names the cause, a deformer that must be
continuous across a discontinuity (the lips parting); the layers remove it:

- **Base.** Everything outside the region that moves is the rest image,
  pixel for pixel (:func:`region_weights` is exactly 0 there).
- **Face.** Inside it, the warped images are blended as eq. 6.2 says, and
  composited onto the base through a feathered mask around the frame's moving
  landmarks.
- **Lips.** The lip band is warped piecewise-affinely on a fixed
  triangulation between the outer and inner lip contours (:class:`LipMesh`):
  a band of triangles maps onto the source's band, so the lips part and close
  without the fold a smooth warp must make when two points a pixel apart map
  to points a mouth-height apart.
- **Interior.** Inside the frame's inner-lip contour the mouth is drawn from
  the images that show it (:class:`MouthInterior`): the upper teeth stay with
  the skull, the lower teeth move rigidly with the jaw, never stretched, over
  a dark cavity; the lips are composited over it.
"""

import cv2
import numpy as np

from ..visemes.template import CONTOURS

__all__ = ["LipMesh", "MouthInterior", "region_weights", "close_lips", "lip_pairs", "MOVING_GROUPS"]

MOVING_GROUPS = ("jaw", "cheek", "outer_lip", "inner_lip", "teeth")
"""Landmark groups whose motion the face layer shows; eyes and brows stay with the base."""

_SHIFT = 4  # sub-pixel bits for OpenCV's polygon fills
_FILL = 1 << _SHIFT


def _fixed_point(points):
    return np.round(np.asarray(points) * _FILL).astype(np.int32)


def polygon_mask(polygon, box, *, antialias=True):
    """Rasterise `polygon` ((n, 2) pixel-centre coordinates) over `box` (x0, y0, x1, y1): float32 in [0, 1]."""
    x0, y0, x1, y1 = box
    mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    if len(polygon) >= 3:
        cv2.fillPoly(mask, [_fixed_point(np.asarray(polygon) - [x0, y0])], 255,
                     lineType=cv2.LINE_AA if antialias else cv2.LINE_8, shift=_SHIFT)
    return mask.astype(np.float32) / 255.0


def _box(points, pad, width, height):
    lo = np.floor(points.min(axis=0) - pad).astype(int)
    hi = np.ceil(points.max(axis=0) + pad).astype(int) + 1
    return (max(0, lo[0]), max(0, lo[1]), min(width, hi[0]), min(height, hi[1]))


def region_weights(points, width, height, *, margin, feather):
    """Return the face layer's feathered mask around `points`: 1 within `margin` of their hull, 0 beyond.

    The weight falls as a smoothstep from 1 at `margin` px outside the hull
    to 0 at ``margin + feather`` px. It is computed at up to quarter resolution
    (a smooth ramp loses nothing) and clipped so that pixels beyond the ramp
    are exactly the base's.

    Returns
    -------
    weights : (h, w) float32 ndarray
    box : (x0, y0, x1, y1)
        Where `weights` lies in the image; outside it the weight is 0.
    """
    # The coarser the grid, the further the ramp strays from where it should be: at most a quarter
    # of the feather per cell, and no coarser than 4 px (a cell is a third of a 512 px face's feather).
    q = int(np.clip(feather // 4, 1, 4))
    box = _box(points, margin + feather + 2 + q, width, height)
    x0, y0, x1, y1 = box
    small = (max(1, -(-(x1 - x0) // q)), max(1, -(-(y1 - y0) // q)))
    hull = cv2.convexHull(np.asarray(points, dtype=np.float32)).reshape(-1, 2)
    inside = np.zeros((small[1], small[0]), dtype=np.uint8)
    cv2.fillPoly(inside, [_fixed_point((hull - [x0, y0] + 0.5) / q - 0.5)], 255, shift=_SHIFT)
    # Distance (quarter-resolution pixels) from the hull, 0 inside it. The 5x5 chamfer mask, not
    # DIST_MASK_PRECISE: OpenCV's exact transform differs by a few 1e-6 from call to call (measured),
    # which can turn a pixel over a grey level, and frames must be the same, byte for byte.
    distance = cv2.distanceTransform(255 - inside, cv2.DIST_L2, cv2.DIST_MASK_5) * q
    t = np.clip((distance - margin) / feather, 0.0, 1.0)
    small_weights = 1.0 - t * t * (3.0 - 2.0 * t)
    weights = cv2.resize(small_weights, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
    weights[weights < 1.0 / 1024] = 0.0
    weights[weights > 1.0 - 1.0 / 1024] = 1.0
    return weights, box


def lip_pairs(names):
    """Return the (upper, lower) index pairs of inner-lip landmarks: ``upper_inner_X`` with ``lower_inner_X``."""
    index = {name: k for k, name in enumerate(names)}
    return [(k, index["lower" + name[5:]]) for name, k in index.items()
            if name.startswith("upper_inner") and "lower" + name[5:] in index]


def close_lips(geometry, pairs, corners):
    """Return `geometry` with lips that cross put together: an inner-lip pair whose lower point is above its upper.

    "Above" is along the mouth's vertical, the normal to the line between
    `corners` (two landmark indices). Lips cannot pass through each other;
    a trajectory that overshoots a closure (or a shape model that rounds it)
    puts both points of the pair at their midpoint: closed.
    """
    if not pairs:
        return geometry
    left, right = geometry[corners[0]], geometry[corners[1]]
    across = right - left
    down = np.array([-across[1], across[0]]) / max(np.hypot(*across), 1e-9)
    out = geometry
    for upper, lower in pairs:
        if (geometry[lower] - geometry[upper]) @ down < 0:
            if out is geometry:
                out = geometry.copy()
            out[upper] = out[lower] = (geometry[upper] + geometry[lower]) / 2
    return out


def _zip(top, bottom, key):
    """Triangles between two chains of landmark indices ordered left to right, by the x of `key`."""
    triangles, i, j = [], 0, 0
    while i < len(top) - 1 or j < len(bottom) - 1:
        if j == len(bottom) - 1 or (i < len(top) - 1 and key[top[i + 1], 0] <= key[bottom[j + 1], 0]):
            triangle = (top[i], top[i + 1], bottom[j])
            i += 1
        else:
            triangle = (top[i], bottom[j + 1], bottom[j])
            j += 1
        if len(set(triangle)) == 3:
            triangles.append(triangle)
    return triangles


def _signed_areas(geometry, triangles):
    a, b, c = geometry[triangles[:, 0]], geometry[triangles[:, 1]], geometry[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


class LipMesh:
    """A fixed triangulation of the lips: the band between the outer and inner contours, and the mouth opening.

    Each contour is split at its corners into an upper and a lower chain,
    and each pair of chains is zipped into triangles in order of x on a
    reference geometry. Every triangle then has points on both chains, so
    it keeps its orientation however the lips move, short of a point
    crossing the other contour. The opening's triangles collapse when the
    lips close; the interior layer covers them when they are open.

    Parameters
    ----------
    names : sequence of str
        The set's landmark names; it must have the template's lip contours.
    reference : (n, 2) ndarray
        A geometry with the mouth open (for the x order of the chains).
    """

    def __init__(self, names, reference):
        index = {name: k for k, name in enumerate(names)}
        outer = [index[n] for n in CONTOURS["outer_lip"][:-1]]
        inner = [index[n] for n in CONTOURS["inner_lip"][:-1]]
        self.outer, self.inner = np.array(outer), np.array(inner)

        def chains(ring):
            # Split at the leftmost and rightmost points of the reference: the corners.
            xs = reference[ring, 0]
            a, b = int(np.argmin(xs)), int(np.argmax(xs))
            ring = ring[a:] + ring[:a]
            b = (b - a) % len(ring)
            first, second = ring[:b + 1], [ring[0]] + ring[b:][::-1]
            # The chain with the smaller mean y is the upper one (image y grows downwards).
            if reference[first, 1].mean() > reference[second, 1].mean():
                first, second = second, first
            return first, second

        (outer_up, outer_down), (inner_up, inner_down) = chains(outer), chains(inner)
        band = _zip(outer_up, inner_up, reference) + _zip(inner_down, outer_down, reference)
        opening = _zip(inner_up, inner_down, reference)
        self.triangles = np.array(band + opening, dtype=np.int64)
        self.is_band = np.arange(len(self.triangles)) < len(band)
        areas = _signed_areas(reference, self.triangles)
        self.orientation = np.sign(areas)
        self.orientation[self.orientation == 0] = 1.0

    @classmethod
    def for_set(cls, names, geometries):
        """Return the mesh of a set with the template's lip contours (None without them), on its most open geometry."""
        needed = set(CONTOURS["outer_lip"]) | set(CONTOURS["inner_lip"])
        if not needed <= set(names):
            return None
        index = {name: k for k, name in enumerate(names)}
        inner = [index[n] for n in CONTOURS["inner_lip"][:-1]]
        reference = max(geometries, key=lambda g: abs(_polygon_area(g[inner])))
        return cls(names, reference)

    def outer_polygon(self, geometry):
        """Return the outer lip contour of `geometry`, ``(k, 2)``."""
        return geometry[self.outer]

    def inner_polygon(self, geometry):
        """Return the inner lip contour of `geometry`, ``(k, 2)``: the mouth opening."""
        return geometry[self.inner]

    def flipped(self, geometry):
        """Return which band triangles of `geometry` are turned over (signed area against the reference's)."""
        areas = _signed_areas(geometry, self.triangles[self.is_band]) * self.orientation[self.is_band]
        return areas < -0.05  # px^2: less is a degenerate triangle, not a flip

    def maps(self, frame, sources, box):
        """Return the piecewise-affine backward maps over `box`: for each pixel, where to read in each source.

        Parameters
        ----------
        frame : (n, 2) ndarray
            The frame's geometry (output pixel centres).
        sources : list of (n, 2) ndarray
        box : (x0, y0, x1, y1)

        Returns
        -------
        maps : list of (h, w, 2) float32 ndarray
        covered : (h, w) bool ndarray
            Pixels inside a triangle; the maps are meaningless elsewhere.
        """
        x0, y0, x1, y1 = box
        ids = np.full((y1 - y0, x1 - x0), 255, dtype=np.uint8)
        corners = frame[self.triangles]  # (m, 3, 2)
        areas = np.abs(_signed_areas(frame, self.triangles))
        fixed = _fixed_point(corners - [x0, y0])
        # The opening first, so the band wins on the edges they share.
        for k in np.argsort(self.is_band, kind="stable"):
            if areas[k] > 1e-3:
                cv2.fillConvexPoly(ids, fixed[k], int(k), shift=_SHIFT)
        covered = ids != 255
        # Affine maps frame triangle -> source triangle: [x y 1] M = source. Each coefficient is looked up
        # per pixel from a table indexed by the triangle's number (row 255, no triangle, is zero).
        homogeneous = np.concatenate([corners, np.ones((len(corners), 3, 1))], axis=2)
        usable = np.flatnonzero(areas > 1e-3)
        xs = np.arange(x0, x1, dtype=np.float32)[None, :]
        ys = np.arange(y0, y1, dtype=np.float32)[:, None]
        out = []
        for source in sources:
            table = np.zeros((256, 3, 2), dtype=np.float32)
            table[usable] = np.linalg.solve(homogeneous[usable], source[self.triangles[usable]])
            field = np.empty((y1 - y0, x1 - x0, 2), dtype=np.float32)
            for axis in range(2):
                a, b, c = (np.take(table[:, row, axis], ids) for row in range(3))
                field[..., axis] = a * xs + b * ys + c
            out.append(field)
        return out, covered


def _polygon_area(points):
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


_THREE_PX = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
_TWO_PX = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))

def _moved_into(mask, pixels, offset, size):
    """`mask` and `pixels` translated by `offset` into an area of `size`: a copy for whole pixels, else resampled."""
    width, height = size
    dx, dy = offset
    if float(dx).is_integer() and float(dy).is_integer():
        # The upper teeth stay put, the usual case: slicing, no resampling.
        a = np.zeros((height, width), dtype=np.float32)
        c = np.zeros((height, width, 3), dtype=np.float32)
        dx, dy = int(dx), int(dy)
        h, w = mask.shape
        sx0, sy0 = max(0, -dx), max(0, -dy)
        tx0, ty0 = max(0, dx), max(0, dy)
        tw, th = min(w - sx0, width - tx0), min(h - sy0, height - ty0)
        if tw > 0 and th > 0:
            a[ty0:ty0 + th, tx0:tx0 + tw] = mask[sy0:sy0 + th, sx0:sx0 + tw]
            c[ty0:ty0 + th, tx0:tx0 + tw] = pixels[sy0:sy0 + th, sx0:sx0 + tw]
        return a, c
    matrix = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    return (cv2.warpAffine(mask, matrix, size, flags=cv2.INTER_LINEAR, borderValue=0.0),
            cv2.warpAffine(pixels, matrix, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))


DEFAULT_CAVITY = np.array([0.10, 0.03, 0.04])
"""RGB of the mouth's cavity where no image shows an interior: a dark red-brown."""


class MouthInterior:
    """The mouth interior as its own layer: teeth that move rigidly, over a dark cavity.

    Each source image's interior (inside its inner-lip contour) is split at
    the midline between its upper and lower inner lip, or halfway between
    its incisor edges when the set has ``upper_teeth`` and ``lower_teeth``
    landmarks. The upper part stays where it is (the upper teeth are fixed
    to the skull, and a registered set holds the skull still); the lower part
    moves with the jaw. A frame's interior is the frame's images' interiors,
    placed so, weighted as the frame blends the images; where they do not
    reach, the interior of the set's most open image, placed the same way;
    where that does not reach, the cavity's colour.

    Parameters
    ----------
    names : sequence of str
    geometries : dict of str to (n, 2) ndarray
        Each image's geometry in output pixel-centre coordinates.
    image : callable
        ``image(label)``: the image at the output size.
    mesh : LipMesh
    """

    def __init__(self, names, geometries, image, mesh):
        self.geometries, self._image, self.mesh = geometries, image, mesh
        index = {name: k for k, name in enumerate(names)}
        self.pairs = lip_pairs(names)
        self.teeth = (index["upper_teeth"], index["lower_teeth"]) if {"upper_teeth", "lower_teeth"} <= set(index) \
            else None
        self.chin = index.get("chin")
        angles = [index[n] for n in ("jaw_l_angle", "jaw_r_angle") if n in index]
        self.angles = angles
        self.reference = max(geometries, key=lambda label: abs(_polygon_area(mesh.inner_polygon(geometries[label]))))
        self._layers = {}
        self._cavity = None

    def _upper(self, geometry):
        """Return the upper part of an image's interior as a polygon: above the split line."""
        inner = self.mesh.inner_polygon(geometry)
        upper = np.array([geometry[u] for u, _ in self.pairs])
        lower = np.array([geometry[v] for _, v in self.pairs])
        middle = (upper + lower) / 2
        if self.teeth is not None:
            t = geometry[list(self.teeth)].mean(axis=0)
            centre = middle[np.argmin(np.abs(middle[:, 0] - t[0]))]
            middle = middle + [0.0, t[1] - centre[1]]
        middle = middle[np.argsort(middle[:, 0])]
        ring = list(self.mesh.inner)
        left, right = (ring[int(np.argmin(geometry[ring, 0]))], ring[int(np.argmax(geometry[ring, 0]))])
        line = np.vstack([geometry[left], middle, geometry[right]])
        top = inner[inner[:, 1] <= np.interp(inner[:, 0], line[:, 0], line[:, 1])]
        top = top[np.argsort(top[:, 0])]
        return np.vstack([line, top[::-1]])

    def layers(self, label):
        """Return image `label`'s upper and lower interior layers, each ``(pixels, alpha, (x0, y0))`` or None."""
        if label not in self._layers:
            geometry = self.geometries[label]
            image = self._image(label)
            height, width = image.shape[:2]
            inner = self.mesh.inner_polygon(geometry)
            box = _box(inner, 2, width, height)
            x0, y0, x1, y1 = box
            # The pixels wholly inside, less two: the contour's own pixels are part lip,
            # and a sliver of a gap (a mouth at rest) is lip edge and shadow, not teeth.
            whole = cv2.erode(polygon_mask(inner, box, antialias=False), _TWO_PX) > 0
            upper = polygon_mask(self._upper(geometry), box, antialias=False) > 0
            pixels = image[y0:y1, x0:x1].astype(np.float32)
            if image.dtype == np.uint8:
                pixels /= 255.0
            out = []
            # Split the one mask, so the two parts meet without a seam.
            for part in (whole & upper, whole & ~upper):
                out.append((pixels, part.astype(np.float32), (x0, y0)) if part.any() else None)
            self._layers[label] = out
        return self._layers[label]

    def cavity(self):
        """RGB of the cavity: the darkest quarter of the most open image's interior, or :data:`DEFAULT_CAVITY`."""
        if self._cavity is None:
            pixels = [p[a > 0.99] for p, a, _ in filter(None, self.layers(self.reference))]
            pixels = np.vstack(pixels) if pixels else np.zeros((0, 3))
            if len(pixels) < 16:
                self._cavity = DEFAULT_CAVITY.astype(np.float32)
            else:
                luminance = pixels @ [0.299, 0.587, 0.114]
                dark = pixels[luminance <= np.quantile(luminance, 0.25)]
                self._cavity = np.median(dark, axis=0).astype(np.float32)
        return self._cavity

    def _shifts(self, label, frame):
        """(upper, lower) translations of image `label`'s interior layers onto the frame."""
        source = self.geometries[label]
        if self.teeth is not None:
            upper, lower = self.teeth
            return frame[upper] - source[upper], frame[lower] - source[lower]
        if self.chin is None:
            lower = np.array([v for _, v in self.pairs])
            return np.zeros(2), (frame[lower] - source[lower]).mean(axis=0)
        # The mandible turns about the condyles, behind the jaw's angles: seen
        # from the front, a point of it moves down in proportion to its
        # distance below them. The lower incisors sit at the lower inner lip.
        axis = source[self.angles, 1].mean() if self.angles else source[:, 1].min()
        teeth = np.mean([source[v, 1] for _, v in self.pairs])
        reach = source[self.chin, 1] - axis
        share = float(np.clip((teeth - axis) / reach, 0.0, 1.0)) if reach > 1e-6 else 1.0
        return np.zeros(2), share * (frame[self.chin] - source[self.chin])

    def _placed(self, label, frame, box):
        """Image `label`'s interior moved onto the frame, over `box`: (colour (h, w, 3), alpha (h, w))."""
        x0, y0, x1, y1 = box
        size = (x1 - x0, y1 - y0)
        colour = np.zeros((size[1], size[0], 3), dtype=np.float32)
        alpha = np.zeros((size[1], size[0]), dtype=np.float32)
        for layer, shift in zip(self.layers(label), self._shifts(label, frame), strict=True):
            if layer is None:
                continue
            pixels, mask, (lx, ly) = layer
            a, c = _moved_into(mask, pixels, (lx + shift[0] - x0, ly + shift[1] - y0), size)
            # Over what is already there: the layers do not overlap, bar a pixel of their shared edge.
            colour += (c - colour) * a[..., None]
            alpha += (1.0 - alpha) * a
        return colour * alpha[..., None], alpha

    def draw(self, face, frame, mix, *, origin=(0, 0)):
        """Draw the interior into `face` (the blended warped images), in place, inside the frame's inner lips.

        Parameters
        ----------
        face : (h, w, 3) ndarray
            uint8 or float32: the frame, or the part of it from `origin` on.
        frame : (n, 2) ndarray
            The frame's geometry.
        mix : list of (label, weight)
        origin : (int, int)
            The image pixel (x, y) at ``face[0, 0]``.
        """
        polygon = self.mesh.inner_polygon(frame)
        if abs(_polygon_area(polygon)) < 0.5:
            return
        ox, oy = origin
        height, width = face.shape[:2]
        box = _box(polygon, 2, ox + width, oy + height)
        box = (max(box[0], ox), max(box[1], oy), box[2], box[3])
        x0, y0, x1, y1 = box
        if x1 - x0 < 1 or y1 - y0 < 1:
            return
        # Three pixels in from the frame's contour, where every image's own layer
        # (two pixels in) reaches: a frame on an image's geometry is that image.
        inside = cv2.erode(polygon_mask(polygon, box), _THREE_PX)
        if inside.max() <= 0:
            return
        total = np.zeros((y1 - y0, x1 - x0, 3), dtype=np.float32)
        cover = np.zeros((y1 - y0, x1 - x0), dtype=np.float32)
        placed = {label: self._placed(label, frame, box) for label in {self.reference, *(lb for lb, _ in mix)}}
        for label, weight in mix:
            colour, alpha = placed[label]
            total += weight * colour
            cover += weight * alpha
        colour, alpha = placed[self.reference]
        fallback = colour + (1.0 - alpha)[..., None] * self.cavity()
        interior = total + (1.0 - cover)[..., None] * fallback
        region = face[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
        scale = 255.0 if face.dtype == np.uint8 else 1.0
        mixed = region.astype(np.float32) + (interior * scale - region) * inside[..., None]
        region[...] = np.round(np.clip(mixed, 0, 255)).astype(np.uint8) if face.dtype == np.uint8 else mixed
