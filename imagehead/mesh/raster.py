"""Drawing a mesh offscreen on the CPU: a vectorised z-buffer with per-pixel (Phong) shading.

Every triangle facing the camera is rasterised at once, in NumPy: each
triangle is cut into rows of samples and each row into the span of samples
inside its three edges, found exactly from integer edge functions (vertices
snapped to 1/16 of a sample, so triangles that share an edge leave no crack;
the arithmetic is on whole numbers below 2**53, exact in float64), and the
nearest triangle at each sample found with one ``np.minimum.at`` over keys
that pack the depth above the triangle's index. A true per-sample depth test,
because the sample head's teeth, tongue and eyeballs sit behind its lips and
lids, where a painter's sort by mean depth draws them in front. The outer
surface goes first; an inner triangle is listed only where tiles of the
frame leave it a chance to show (through the mouth or the eyes), which
changes no sample. Each covered sample then gets the vertex normals,
colours and materials interpolated across its triangle (the attributes'
planes in screen space, one gather per sample), Phong lighting (a key light,
a fill and ambient, a specular highlight as strong and as sharp as the
material says); pixels at an edge in the picture are rasterised again at
2x2 samples and averaged, so edges are anti-aliased.

Chosen by measurement (tools/bench_mesh.py, 2-core CPU): at 512x512 the
sample head (30,912 triangles with its eyes, teeth and tongue) renders in
about 32 ms a frame (30 frames/s) through :class:`~imagehead.mesh.MeshRenderer` (62 ms
before the spans were bounded by float64 division rather than integer
floor division, the interior culled by tiles and the work done in
cache-sized pieces); the earlier painter's fill of the 9600-triangle egg
with one colour per triangle took 22.6 ms, and OpenCV's per-triangle fill
calls alone cost more than the whole z-buffer at this triangle count. Only
exact whole-number and elementwise float arithmetic is involved, in a fixed
order, so the same inputs give the same bytes.
"""

import threading

import cv2
import numpy as np

from ._geometry import face_normals, vertex_normals

__all__ = ["Camera", "render_mesh", "rasterise", "face_normals", "vertex_normals", "DEFAULT_MATERIAL"]

_SUPERSAMPLE = 2
_SUBPIXEL = 16  # fixed-point steps per sample: vertices snap to 1/16 of a sample
_FIXED_LIMIT = 2.0 ** 24  # fixed-point coordinates below this keep every edge product exact in float64
_KEY_BITS = 52  # a key (depth above triangle index) is a whole number float64 holds exactly
_TILE = 8  # samples a side of the tiles that cull hidden interior triangles
_BLOCK = 8192  # samples shaded at a time
_ROWS = 16384  # rows of samples depth-tested at a time
_EMPTY = np.iinfo(np.int64).max
_SCRATCH = threading.local()

DEFAULT_MATERIAL = (0.08, 12.0)
"""Specular strength and shininess (Phong exponent) of a vertex with no material: matte skin."""

AMBIENT = 0.3
"""Light that reaches every surface, as a share of full light."""
FILL = 0.18
"""Strength of the fill light (from the viewer's right, lower), beside the key light's 1 - AMBIENT."""


class Camera:
    """A fixed pinhole camera on the +z axis looking at the origin.

    Parameters
    ----------
    width, height : int
    distance : float
        From the origin, in mesh units.
    fov : float
        Vertical field of view, degrees.
    target : (3,) array_like
        The point the camera looks at.
    """

    def __init__(self, width, height, *, distance=4.6, fov=30.0, target=(0.0, -0.1, 0.0)):
        self.width, self.height = width, height
        self.distance, self.target = distance, np.asarray(target, dtype=np.float64)
        self.focal = 0.5 * height / np.tan(np.radians(fov) / 2)

    def project(self, vertices):
        """Return pixel (x, y) and depth of each vertex."""
        p = vertices - self.target
        depth = self.distance - p[:, 2]
        x = self.width / 2 + self.focal * p[:, 0] / depth
        y = self.height / 2 - self.focal * p[:, 1] / depth
        return np.column_stack([x, y]), depth


def rasterise(xy, depth, faces, width, height):
    """Return the nearest front-facing triangle at every sample, by a per-sample depth test.

    Each triangle is cut into rows of samples and each row into the span of
    samples inside all three edges, found exactly from the integer edge
    functions (so two triangles that share an edge neither overlap nor leave
    a gap between them); only the samples inside are ever listed.

    Parameters
    ----------
    xy : (n, 2) float ndarray
        Vertex positions in samples (x right, y down); a sample's centre is at
        its index + 0.5.
    depth : (n,) float ndarray
        Distance from the camera (positive).
    faces : (m, 3) int ndarray
        Counter-clockwise seen from outside; those clockwise on screen face
        the camera, the rest are culled, and so are those with a corner
        behind the camera or 2**20 samples or more from the frame's corner
        (where the exact arithmetic would run out of bits).
    width, height : int

    Returns
    -------
    (height, width) int32 ndarray
        The triangle's index, or -1 where no triangle covers the sample.
        Where two triangles are equally near, the lower index wins.
    """
    return _nearest(xy, depth, faces, width, height).reshape(height, width)


def _facing(xy, depth, faces):
    """Return the triangles that face the camera (clockwise on screen) and lie in front of it."""
    i, j, k = (np.ascontiguousarray(faces[:, c]) for c in range(3))
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    area = (x[j] - x[i]) * (y[k] - y[i]) - (x[k] - x[i]) * (y[j] - y[i])
    near = (depth[i] > 0) & (depth[j] > 0) & (depth[k] > 0)
    return np.flatnonzero((area < 0) & near)


class _Triangles:
    """The drawable triangles of a pass, and what placing them on the frame needs.

    Only what the whole pass needs is worked out here; each piece that is
    drawn works out its triangles' edges and depth planes itself
    (:meth:`setup`), so that its arrays stay small.

    Attributes
    ----------
    index : (t,) int ndarray
        The drawable triangles among the pass's faces: front-facing, in front
        of the camera, covering some row of sample centres on the frame, and
        no corner :data:`_FIXED_LIMIT` fixed-point steps or more off it.
    y0, y1, x0, x1 : (t,) float ndarray
        Their first and last rows and columns of samples on the frame.
    corners : (6, t) float ndarray
        Their corners in fixed point (whole numbers): ``ax, ay, bx, by, cx, cy``.
    depths : (3, t) float ndarray
        Their corners' depths in key steps above the pass's nearest corner.
    near : (t,) float ndarray
        Each one's nearest corner, in key steps.
    bits : int
        Low bits of a key that hold the triangle's index.
    """

    def __init__(self, xy, depth, faces, width, height):
        s, half = _SUBPIXEL, _SUBPIXEL / 2
        xy = np.asarray(xy, dtype=np.float64)
        qx, qy = np.round(xy[:, 0] * s), np.round(xy[:, 1] * s)  # whole numbers: float64 holds them exactly
        corners = [np.ascontiguousarray(faces[:, c]) for c in range(3)]
        ax, bx, cx = (qx[c] for c in corners)
        ay, by, cy = (qy[c] for c in corners)
        lo_x, hi_x = np.minimum(np.minimum(ax, bx), cx), np.maximum(np.maximum(ax, bx), cx)
        lo_y, hi_y = np.minimum(np.minimum(ay, by), cy), np.maximum(np.maximum(ay, by), cy)
        x0, x1 = np.maximum(np.ceil((lo_x - half) / s), 0), np.minimum(np.floor((hi_x - half) / s), width - 1)
        y0, y1 = np.maximum(np.ceil((lo_y - half) / s), 0), np.minimum(np.floor((hi_y - half) / s), height - 1)
        area = (cx - ax) * (by - ay) - (bx - ax) * (cy - ay)  # twice the area, > 0 when clockwise on screen
        d = [depth[c] for c in corners]
        bounded = np.maximum(np.maximum(-lo_x, hi_x), np.maximum(-lo_y, hi_y)) < _FIXED_LIMIT
        keep = np.flatnonzero((area > 0) & (x1 >= x0) & (y1 >= y0) & (d[0] > 0) & (d[1] > 0) & (d[2] > 0)
                              & bounded)
        self.index, self.bits = keep, max(len(faces), 1).bit_length()
        self.x0, self.x1, self.y0, self.y1 = x0[keep], x1[keep], y0[keep], y1[keep]
        self.corners = np.array([v[keep] for v in (ax, ay, bx, by, cx, cy)])
        d = np.array([v[keep] for v in d])
        lo = float(d.min()) if len(keep) else 0.0
        scale = 2.0 ** (_KEY_BITS - self.bits - 1) / max((float(d.max()) - lo) if len(keep) else 0.0, 1e-12)
        self.depths = (d - lo) * scale
        self.near = self.depths.min(axis=0)

    def setup(self, chosen):
        """Return the edges and depth planes of the triangles `chosen`: ``(edges, zc, zx, zy)``.

        `edges` ``(c, 11)`` as :func:`_edge_bounds` gives them; depth over
        the screen is ``zc + zx x + zy y`` key steps.
        """
        ax, ay, bx, by, cx, cy = np.take(self.corners, chosen, axis=1)
        edges = ((cx, cy, ax, ay), (ax, ay, bx, by), (bx, by, cx, cy))
        # Each edge's a (see _edge_bounds) decides the triangle's group: two rising edges, two falling, or a level one.
        a = [y1 - y0 for x0, y0, x1, y1 in edges]
        up = (a[0] > 0).astype(np.int8) + (a[1] > 0) + (a[2] > 0)
        level = (a[0] == 0) | (a[1] == 0) | (a[2] == 0)
        group = np.where(up == 2, 0, np.where(level, 2, 1))
        return (_edge_bounds(edges, group, _SUBPIXEL / 2, _SUBPIXEL),
                *_depth_plane((ax, ay, bx, by, cx, cy), np.take(self.depths, chosen, axis=1)))


def _edge_bounds(edges, group, half, s):
    """Each triangle's edges as its rows' bounds use them: ``edges`` of :class:`_Triangles`.

    An edge from ``(x0, y0)`` to ``(x1, y1)`` (fixed point) has the edge
    function ``e = a X + b Y + c`` with ``a = y1 - y0``, ``b = x0 - x1``,
    inside where ``e >= 0``. At sample ``(x, y)``, ``X = s x + half``: an
    edge with ``a > 0`` bounds the row on the left (``x >= (p y + q) / d``),
    one with ``a < 0`` on the right (``x <= ...``), and a level one (the
    top or the bottom) not at all within the rows the triangle spans. A
    triangle has two left edges and a right one (group 0), a left and two
    right (1), or a left, a right and a level one (2). They are ordered
    left, right, the third, and the third's bound is added to a left (0
    or -inf) and a right (0 or inf) offset, so that every triangle's span
    is ``ceil(max(u0, u2 + left)) .. floor(min(u1, u2 + right))`` for its
    bounds ``u``: ``(t, 11)``, ``p, q, d`` of each edge and the offsets.

    Parameters
    ----------
    edges : three tuples of four (t,) float ndarray
        Each edge's start and end, ``x0, y0, x1, y1``.
    group : (t,) int ndarray
    """
    a = [y1 - y0 for x0, y0, x1, y1 in edges]
    b = [x0 - x1 for x0, y0, x1, y1 in edges]
    c = [-(ae * x0 + be * y0) for ae, be, (x0, y0, x1, y1) in zip(a, b, edges, strict=True)]
    rise = (a[1] > 0).astype(np.intp) + 2 * (a[2] > 0)  # the one rising (left) edge in groups 1 and 2
    fall = (a[1] < 0).astype(np.intp) + 2 * (a[2] < 0)  # the one falling (right) edge in groups 0 and 2
    first = np.where(group == 0, (fall + 1) % 3, rise)
    second = np.where(group == 1, (rise + 1) % 3, fall)
    columns = np.arange(len(group))
    order = [o * len(group) + columns for o in (first, second, 3 - first - second)]
    p = np.concatenate([-be * s for be in b])
    q = np.concatenate([-(ae + be) * half - ce for ae, be, ce in zip(a, b, c, strict=True)])
    d = np.concatenate([ae * s for ae in a])
    out = np.empty((len(group), 11))
    for k, o in enumerate(order):
        out[:, 3 * k], out[:, 3 * k + 1], out[:, 3 * k + 2] = p[o], q[o], d[o]
    level = group == 2  # the third edge is level: a bound of 0 that the offsets leave out
    out[level, 6:9] = (0.0, 0.0, 1.0)
    out[:, 9] = np.where(group == 0, 0.0, -np.inf)
    out[:, 10] = np.where(group == 1, 0.0, np.inf)
    return out


def _depth_plane(corners, depth):
    """Depth as a plane over the screen in key steps: ``(zc, zx, zy)`` for ``zc + zx x + zy y``.

    The plane is that of the snapped (fixed-point) triangle, whose doubled
    area is a positive whole number, so it is bounded by the corners'
    depths `depth` ``(3, t)`` everywhere inside.
    """
    ax, ay, bx, by, cx, cy = corners
    za, zb, zc = depth
    area = (cx - ax) * (by - ay) - (bx - ax) * (cy - ay)
    s = _SUBPIXEL
    # Gradients per fixed-point step from the edges' cross products; times s per sample.
    zx = ((zb - za) * (cy - ay) - (zc - za) * (by - ay)) / -area * s
    zy = ((zc - za) * (bx - ax) - (zb - za) * (cx - ax)) / -area * s
    return za - zx * (ax / s) - zy * (ay / s), zx, zy


def _spans(tri, chosen, edges, width):
    """Return the rows of samples of the triangles `chosen` and their spans inside: ``(t, y, left, length)``.

    `edges` are theirs (:meth:`_Triangles.setup`); `t` indexes `chosen`. A
    row's span may be empty (length 0). Each bound is the exact floor or
    ceiling of a quotient of whole numbers below 2**53, which float64
    division rounds correctly (see :func:`_edge_bounds`).
    """
    y0 = tri.y0[chosen]
    rows = (tri.y1[chosen] - y0).astype(np.intp) + 1
    ends = np.cumsum(rows)
    t = np.repeat(np.arange(len(chosen)), rows)
    y = y0[t] + (np.arange(len(t)) - np.repeat(ends - rows, rows))
    edges = np.take(edges, t, axis=0)  # whole rows of 11 gather faster than 11 columns
    u0, u1, u2 = ((edges[:, 3 * e] * y + edges[:, 3 * e + 1]) / edges[:, 3 * e + 2] for e in range(3))
    left = np.ceil(np.maximum(u0, u2 + edges[:, 9]))
    right = np.floor(np.minimum(u1, u2 + edges[:, 10]))
    np.maximum(left, 0, out=left)
    np.minimum(right, width - 1, out=right)
    return t, y, left, np.maximum(right - left + 1, 0).astype(np.intp)


def _draw(tri, chosen, buffer, width, lookup=None, spans=None):
    """Depth-test the triangles `chosen` into `buffer`, keys ``depth << bits | index`` (the lowest wins).

    With `lookup`, `buffer` holds only the samples `lookup` gives a place to,
    and `spans(y, left, length)`, if given, says which spans may hold one.
    The triangles go in pieces of about :data:`_ROWS` rows, so that every
    temporary stays in the cache (and the allocator reuses its memory
    rather than asking the system for fresh pages, which is slow).
    """
    rows = np.cumsum((tri.y1[chosen] - tri.y0[chosen]).astype(np.intp) + 1)
    cuts = np.searchsorted(rows, np.arange(_ROWS, rows[-1] if len(rows) else 0, _ROWS))
    for piece in np.split(chosen, cuts):
        if len(piece):
            _draw_piece(tri, piece, buffer, width, lookup, spans)


def _draw_piece(tri, chosen, buffer, width, lookup, spans):
    """:func:`_draw` for some of the triangles.

    Keys step along a span by a whole number: the depth's gradient rounded
    to a key step, which strays from the plane by half a step (of 2**(51 -
    bits) over the depth range) a sample, and whose product with the
    step stays within the depth range, as every sample of a span lies in
    its triangle.
    """
    edges, zc, zx, zy = tri.setup(chosen)
    t, y, left, length = _spans(tri, chosen, edges, width)
    if spans is not None:
        length[~spans(y, left, length)] = 0
    top = 2.0 ** (_KEY_BITS - tri.bits)
    zx = zx[t]
    start = np.clip(zc[t] + zx * (left + 0.5) + zy[t] * (y + 0.5), 0, top)
    first = (np.rint(start).astype(np.int64) << tri.bits) | tri.index[chosen][t]
    slope = np.rint(np.clip(zx, -top, top)).astype(np.int64) << tri.bits
    owner = np.repeat(np.arange(len(t)), length)  # intp: numpy gathers fastest by it
    step = np.arange(len(owner)) - (np.cumsum(length) - length)[owner]
    key = slope[owner] * step
    key += first[owner]
    pixel = (y * width + left).astype(np.intp)[owner]
    pixel += step
    if lookup is not None:  # only the samples asked for, each in its own slot
        pixel = lookup[pixel]
        wanted = pixel >= 0
        pixel, key = pixel[wanted], key[wanted]
    np.minimum.at(buffer, pixel, key)


def _unhidden(tri, chosen, buffer, width, height):
    """Those of the triangles `chosen` that may show in front of what `buffer` holds.

    By tiles: a triangle within 2x2 tiles of :data:`_TILE` samples whose
    nearest corner is farther than everything drawn in those tiles (with no
    empty sample there) cannot win a sample, so it is dropped; any other is
    kept. Drawing the outer surface first, this drops most of the teeth,
    tongue, mouth and eyeballs behind the lips and lids before their spans
    are listed, and the depth test stays exact.
    """
    n = _TILE
    grid = buffer.reshape(height, width)
    if height % n or width % n:
        padded = np.full((-(-height // n) * n, -(-width // n) * n), _EMPTY, dtype=np.int64)
        padded[:height, :width] = grid
        grid = padded
    rows, columns = grid.shape
    bands = grid.reshape(rows // n, n, columns).max(axis=1)
    tiles = bands[:, ::n].copy()
    for k in range(1, n):
        np.maximum(tiles, bands[:, k::n], out=tiles)
    tx0, tx1 = (tri.x0[chosen] // n).astype(np.intp), (tri.x1[chosen] // n).astype(np.intp)
    ty0, ty1 = (tri.y0[chosen] // n).astype(np.intp), (tri.y1[chosen] // n).astype(np.intp)
    farthest = np.maximum(np.maximum(tiles[ty0, tx0], tiles[ty0, tx1]), np.maximum(tiles[ty1, tx0], tiles[ty1, tx1]))
    # A margin of 2**-20 of the depth range for the rounding of the planes.
    nearest = (np.maximum(tri.near[chosen] - 2.0 ** (_KEY_BITS - tri.bits - 21), 0)).astype(np.int64) << tri.bits
    small = (tx1 - tx0 <= 1) & (ty1 - ty0 <= 1)
    return chosen[~small | (farthest >= nearest)]


def _nearest(xy, depth, faces, width, height, slots=None, first=None):
    """:func:`rasterise` over the whole frame, flattened, or over `slots` only.

    `slots` is ``(lookup, samples[, spans])``: `lookup` ``(height * width,)``
    gives each sample's place among `samples` or -1; the result then has
    one entry per place, and samples elsewhere are dropped before the depth
    test (and spans that `spans` rules out, see :func:`_draw`, before they
    are listed).

    `first` ``(m,)`` bool marks the triangles to draw first (the outer
    surface, whole frame only); the others are then drawn only where
    :func:`_unhidden` says they may show. The result is the same.
    """
    faces = np.asarray(faces)
    tri = _Triangles(xy, depth, faces, width, height)
    if slots is None:
        buffer = _scratch("depth", height * width, np.int64, _EMPTY)
        buffer[:] = _EMPTY
    else:
        buffer = np.full(len(slots[1]), _EMPTY, dtype=np.int64)
    everything = np.arange(len(tri.index))
    if first is None or slots is not None:
        _draw(tri, everything, buffer, width, *(slots[:1] + slots[2:] if slots is not None else ()))
    else:
        outside = np.asarray(first, dtype=bool)[tri.index]
        _draw(tri, everything[outside], buffer, width)
        _draw(tri, _unhidden(tri, everything[~outside], buffer, width, height), buffer, width)
    ids = (buffer & ((1 << tri.bits) - 1)).astype(np.int32)
    ids[ids == (1 << tri.bits) - 1] = -1  # no index has all its bits set: the empty key's low bits
    return ids


def _scratch(name, size, dtype, fill):
    """Return a work array of `size` elements kept from frame to frame (one per thread), as it was left.

    Frame-sized arrays allocated afresh every frame come from pages the
    system has to fault in anew, which costs more than the work on them. A
    new one is filled with `fill`.
    """
    store = _SCRATCH.__dict__
    array = store.get(name)
    if array is None or array.shape != (size,) or array.dtype != dtype:
        array = store[name] = np.full(size, fill, dtype)
    return array


def _planes(xy, faces, attributes):
    """Return each triangle's attributes as planes over the screen, ``(3k, m)`` float32: ``a x + b y + c``.

    Rows ``0:k`` hold every attribute's ``a``, ``k:2k`` its ``b`` and
    ``2k:3k`` its ``c``, so that gathering the planes of the samples'
    triangles gives each coefficient a contiguous row.

    Parameters
    ----------
    xy : (n, 2) float ndarray
        Vertex positions in samples.
    faces : (m, 3) int ndarray
    attributes : (n, k) float ndarray
    """
    corners = [np.ascontiguousarray(faces[:, c]) for c in range(3)]
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    (x0, x1, x2), (y0, y1, y2) = (x[c] for c in corners), (y[c] for c in corners)
    e1x, e1y, e2x, e2y = x1 - x0, y1 - y0, x2 - x0, y2 - y0
    det = e1x * e2y - e2x * e1y
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    # Barycentric weights of corners 1 and 2 at (x, y): the inverse of [e1 e2] applied to (x, y) - p0.
    w1x, w1y, w2x, w2y = (v.astype(np.float32) for v in (e2y / det, -e2x / det, -e1y / det, e1x / det))
    table = np.ascontiguousarray(np.asarray(attributes, dtype=np.float32).T)  # (k, n)
    a0, a1, a2 = (np.take(table, c, axis=1) for c in corners)
    d1, d2 = a1 - a0, a2 - a0
    gx = w1x * d1 + w2x * d2
    gy = w1y * d1 + w2y * d2
    return np.concatenate([gx, gy, a0 - gx * x0.astype(np.float32) - gy * y0.astype(np.float32)])


def _lights(light):
    """Return the key light, the fill light and the half-vector of the key (to a viewer on +z), unit length."""
    key = np.asarray(light, dtype=np.float64)
    key = key / np.linalg.norm(key)
    fill = np.array([-key[0], -0.3, key[2]])
    fill /= np.linalg.norm(fill)
    halfway = key + [0.0, 0.0, 1.0]
    return key, fill, halfway / np.linalg.norm(halfway)


def _shade(values, lights):
    """Phong-shade interpolated attributes, ``(8, p)`` float32: normal, albedo, specular strength, shininess.

    Parameters
    ----------
    values : (8, p) float32 ndarray
    lights : tuple of three (3,) ndarray
        As :func:`_lights` gives them.

    Returns
    -------
    (3, p) float32 ndarray
        Linear RGB, about [0, 1].
    """
    key, fill, halfway = lights
    nx, ny, nz = values[0], values[1], values[2]
    inverse = nx * nx
    inverse += ny * ny
    inverse += nz * nz
    inverse = np.divide(1.0, np.maximum(np.sqrt(inverse, out=inverse), 1e-6, out=inverse), out=inverse)

    def facing(direction):  # in place, one temporary: the shading's arrays stay few and in the cache
        d = direction.astype(np.float32)
        out = nx * d[0]
        out += ny * d[1]
        out += nz * d[2]
        out *= inverse
        return np.clip(out, 0.0, 1.0, out=out)

    diffuse = facing(key)
    diffuse *= 1.0 - AMBIENT
    diffuse += AMBIENT
    diffuse += facing(fill) * FILL
    specular = np.power(facing(halfway), np.maximum(values[7], 1.0), out=inverse)
    specular *= values[6]
    rgb = values[3:6]
    rgb *= diffuse
    rgb += specular
    return rgb


def _interpolate(planes, triangles, x, y):
    """Attributes at sample positions `x`, `y` ``(p,)`` float32 on `triangles` ``(p,)``: ``(k, p)`` float32."""
    k = len(planes) // 3
    g = np.take(planes, triangles, axis=1)  # (3k, p): every row contiguous
    values = g[2 * k:]
    values += g[:k] * x
    values += g[k:2 * k] * y
    return values


def _colour(planes, triangles, x, y, lights):
    """Shaded RGB bytes, ``(3, p)`` uint8, of samples at `x`, `y` on `triangles`, a block at a time.

    Blocks of :data:`_BLOCK` samples keep the gathered planes and the
    shading's temporaries in the cache.
    """
    out = np.empty((3, len(triangles)), np.uint8)
    for start in range(0, len(triangles), _BLOCK):
        block = slice(start, start + _BLOCK)
        rgb = _shade(_interpolate(planes, triangles[block], x[block], y[block]), lights)
        out[:, block] = _to_bytes(rgb)
    return out


def _to_bytes(rgb):
    """Linear values in [0, 1] as bytes, rounded to the nearest level."""
    scaled = np.clip(rgb, 0.0, 1.0) * 255
    return np.rint(scaled, out=scaled).astype(np.uint8)


def _edge_pixels(groups):
    """Return where a pixel or a neighbour (3x3) shows another part or the background: ``(h, w)`` bool.

    `groups` ``(h, w)`` int: -1 for the background.
    """
    kernel = np.ones((3, 3), np.uint8)
    small = groups.max(initial=-1) < 255
    image = (groups + 1).astype(np.uint8) if small else groups.astype(np.float32)
    return cv2.dilate(image, kernel) != cv2.erode(image, kernel)


def _touching(xy, faces, table):
    """Return those of the triangles `faces` whose bounding box (in pixels) holds a pixel of a mask.

    By the mask's integral image `table` ``(h + 1, w + 1)``: four look-ups a triangle.
    """
    height, width = table.shape[0] - 1, table.shape[1] - 1
    corners = [np.ascontiguousarray(faces[:, c]) for c in range(3)]
    box = []
    for axis, size in ((0, width), (1, height)):
        v = np.ascontiguousarray(xy[:, axis])
        a, b, c = (v[k] for k in corners)
        lo = np.floor(np.minimum(np.minimum(a, b), c))
        hi = np.floor(np.maximum(np.maximum(a, b), c)) + 1
        box += [np.clip(lo, 0, size).astype(np.intp), np.clip(hi, 0, size).astype(np.intp)]
    x0, x1, y0, y1 = box
    return np.flatnonzero(table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0] > 0)


def _supersampled(xy, depth, front, edge, width, height):
    """Return the triangle (index into `front`, or -1) at each 2x2 sample of the pixels `edge`, ``(4 e,)``.

    Only the triangles whose bounds touch an edge pixel are drawn, only
    their spans over an edge pixel listed, only their samples in edge
    pixels depth-tested; sample ``j`` of pixel ``i`` is entry ``4 i + j``,
    row by row. Also returns the samples' columns and rows.
    """
    s = _SUPERSAMPLE
    mask = np.zeros((height, width), np.uint8)
    mask.ravel()[edge] = 1
    table = cv2.integral(mask)
    near_edge = _touching(xy, front, table)
    ex = ((edge % width)[:, None] * s + np.tile(np.arange(s), s)).ravel()
    ey = ((edge // width)[:, None] * s + np.repeat(np.arange(s), s)).ravel()
    places = ey * (width * s) + ex
    lookup = _scratch("lookup", (height * s) * (width * s), np.int32, -1)  # -1 but where it is in use
    lookup[places] = np.arange(len(ex), dtype=np.int32)
    # Edge pixels on each row before each column, to skip the spans that cross none.
    before = (table[1:] - table[:-1]).ravel()

    def spans(y, left, length):
        row = (y.astype(np.intp) // s) * (width + 1)
        first = left.astype(np.intp)
        return before[row + (first + length - 1) // s + 1] > before[row + first // s]

    try:
        samples = _nearest(xy * s, depth, front[near_edge], width * s, height * s, slots=(lookup, ex, spans))
    finally:
        lookup[places] = -1  # clean for the next frame
    return np.where(samples >= 0, near_edge[np.maximum(samples, 0)], -1), ex, ey


def render_mesh(vertices, faces, colours, camera, *, background=(0.78, 0.83, 0.87), light=(-0.4, 0.5, 0.75),
                materials=None, normals=None, parts=None, outer=None):
    """Render one frame: return (height, width, 3) uint8 RGB.

    The depth test runs once a pixel (the outer surface first, when
    `outer` is given, so that most of what lies inside it is never
    listed); pixels near an edge in the picture (where a part meets
    another, lips over the mouth, lids over the eyes, or the background)
    are rasterised again at 2x2 samples, from only the triangles whose
    bounds touch them, shaded at each sample and averaged. That
    anti-aliases every edge where the picture is not smooth, at a fraction
    of the cost of supersampling the whole frame; inside a part the
    interpolated normals leave nothing to alias.

    Parameters
    ----------
    vertices : (n, 3) float ndarray
    faces : (m, 3) int ndarray
        Counter-clockwise seen from outside.
    colours : (n, 3) float ndarray
        Albedo in [0, 1].
    camera : Camera
    background : (3,) array_like
        RGB in [0, 1].
    light : (3,) array_like
        Direction towards the key light.
    materials : (n, 2) float ndarray, optional
        Per vertex: specular strength (0 matte, 1 a white highlight) and
        shininess (Phong exponent); default :data:`DEFAULT_MATERIAL`.
    normals : (n, 3) float ndarray, optional
        Vertex normals; default area-weighted from the triangles.
    parts : (m,) int ndarray, optional
        The part each triangle belongs to (skin, teeth, an eye ...): shading
        is smooth within a part and may jump between parts. Default: one part.
    outer : (m,) bool ndarray, optional
        Triangles of the outer surface, whose vertices take their normals
        from them alone (see :func:`vertex_normals`) when `normals` is not
        given, and which are depth-tested before the rest.
    """
    s = _SUPERSAMPLE
    width, height = camera.width, camera.height
    faces = np.asarray(faces)
    xy, depth = camera.project(vertices)
    facing = _facing(xy, depth, faces)
    front = faces[facing]
    first = None if outer is None else np.asarray(outer, dtype=bool)[facing]
    ids = _nearest(xy, depth, front, width, height, first=first)
    # The part of each pixel, -1 for the background (index -1 reads the table's last entry).
    table = np.append(np.zeros(len(front), np.int32) if parts is None else np.asarray(parts)[facing], -1)
    edge = _edge_pixels(table.astype(np.int32)[ids].reshape(height, width)).ravel()
    inner = np.flatnonzero((ids >= 0) & ~edge)
    edge = np.flatnonzero(edge)
    samples, ex, ey = _supersampled(xy, depth, front, edge, width, height)
    shown = np.flatnonzero(samples >= 0)
    image = np.empty((3, height * width), np.uint8)
    fill = _to_bytes(np.asarray(background, dtype=np.float32))
    image[:] = fill[:, None]
    if len(inner) or len(shown):
        if normals is None:
            normals = vertex_normals(vertices, faces, outer=outer)
        if materials is None:
            materials = np.broadcast_to(np.asarray(DEFAULT_MATERIAL, dtype=np.float64), (len(vertices), 2))
        planes = _planes(xy, front, np.column_stack([normals, colours, materials]))
        # Sample (i, j)'s centre is at (i + 0.5, j + 0.5) in its grid; attribute planes over pixels.
        y, x = (v.astype(np.float32) + 0.5 for v in np.divmod(inner, width))
        lights = _lights(light)
        image[:, inner] = _colour(planes, ids[inner], x, y, lights)
        # Edge pixels: the mean of their 2x2 samples' linear colours, the background where none shows.
        x = (ex[shown].astype(np.float32) + 0.5) / s
        y = (ey[shown].astype(np.float32) + 0.5) / s
        per_sample = np.empty((3, len(samples)), np.float32)
        per_sample[:] = np.asarray(background, dtype=np.float32)[:, None]
        for start in range(0, len(shown), _BLOCK):
            block = slice(start, start + _BLOCK)
            values = _interpolate(planes, samples[shown[block]], x[block], y[block])
            per_sample[:, shown[block]] = _shade(values, lights)
        image[:, edge] = _to_bytes(per_sample.reshape(3, len(edge), s * s).mean(axis=2))
    return cv2.merge(list(image.reshape(3, height, width)))
