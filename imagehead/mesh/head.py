"""The sample head: a smooth closed mesh with separate lips, its visemes made by muscles (thesis 6.1).

A latitude-longitude grid shaped into a head (an ellipsoid with brow, eye
sockets, nose, cheeks, lips and chin as smooth bumps). Two rings of vertices
lie a hair apart along the mouth line: the upper and the lower lip's edges,
joined by a band of triangles that opens into the mouth when the jaw drops,
so the mesh stays closed and manifold while the lips move apart. +x is the
head's left (the viewer's right), +y up, +z forward; the head is about 2 units
tall.
"""

import numpy as np

from .muscles import jaw_rotation, linear_muscle, smoothstep, sphincter_muscle

__all__ = ["head_mesh", "viseme_actuations", "apply_actuations", "MOUTH_Y", "SKIN", "LIP", "MOUTH"]

MOUTH_Y = -0.42
_LIP_GAP = 0.002
SKIN = (0.91, 0.71, 0.58)
LIP = (0.74, 0.36, 0.38)
MOUTH = (0.16, 0.04, 0.05)


def _bump(points, centre, radii, height):
    d = ((points - centre) / radii) ** 2
    return height * np.exp(-d.sum(axis=1))


def head_mesh(n_lat=40, n_lon=96):
    """Build the neutral head.

    Returns
    -------
    vertices : (n, 3) float ndarray
    faces : (m, 3) int ndarray
        Counter-clockwise seen from outside.
    colours : (n, 3) float ndarray
        Skin, lips and the mouth band, in [0, 1].
    upper, lower : (n,) bool ndarray
        The two sides of the lip discontinuity, near the mouth.
    """
    # Latitudes from the top (+1) to the bottom (-1) in y of the unit sphere,
    # with the two mouth rings added where the mouth line will land.
    mouth_v = MOUTH_Y / 1.05
    v = np.cos(np.linspace(0.0, np.pi, n_lat))[1:-1]
    # Denser rings over the lips, where the shape changes fastest.
    v = np.concatenate([v[(v < mouth_v - 0.16) | (v > mouth_v + 0.16)], mouth_v + np.linspace(-0.15, 0.15, 16)])
    v = np.sort(np.concatenate([v[np.abs(v - mouth_v) > 0.012], [mouth_v + _LIP_GAP, mouth_v - _LIP_GAP]]))[::-1]
    phi = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False) + np.pi / 2  # seam at the back
    rings = []
    for y in v:
        r = np.sqrt(1 - y * y)
        rings.append(np.column_stack([r * np.cos(phi), np.full(n_lon, y), r * np.sin(phi)]))
    unit = np.vstack([[[0, 1, 0]], *rings, [[0, -1, 0]]])
    faces = []
    top, bottom = 0, len(unit) - 1

    def ring(i):
        return 1 + i * n_lon + np.arange(n_lon)

    first, last = ring(0), ring(len(v) - 1)
    for j in range(n_lon):
        faces.append([top, first[(j + 1) % n_lon], first[j]])
        faces.append([bottom, last[j], last[(j + 1) % n_lon]])
    for i in range(len(v) - 1):
        a, b = ring(i), ring(i + 1)
        for j in range(n_lon):
            j2 = (j + 1) % n_lon
            faces.append([a[j], a[j2], b[j]])
            faces.append([a[j2], b[j2], b[j]])
    faces = np.array(faces)
    # The head: an ellipsoid, narrower at the jaw, with the face's features.
    p = unit * [0.78, 1.05, 0.88]
    jaw_taper = 1 - 0.18 * smoothstep((-p[:, 1] - 0.2) / 0.8)
    p[:, 0] *= jaw_taper
    front = smoothstep(p[:, 2] / 0.88 * 1.6)
    lift = np.zeros(len(p))
    lift += _bump(p, [0, -0.02, 0.9], [0.09, 0.2, 0.3], 0.22)            # nose
    lift += _bump(p, [0, 0.33, 0.85], [0.42, 0.07, 0.4], 0.05)           # brow
    lift -= _bump(p, [0.3, 0.2, 0.8], [0.13, 0.08, 0.3], 0.07)           # eye sockets
    lift -= _bump(p, [-0.3, 0.2, 0.8], [0.13, 0.08, 0.3], 0.07)
    lift += _bump(p, [0.38, -0.12, 0.7], [0.18, 0.14, 0.3], 0.04)        # cheeks
    lift += _bump(p, [-0.38, -0.12, 0.7], [0.18, 0.14, 0.3], 0.04)
    lift += _bump(p, [0, MOUTH_Y + 0.05, 0.85], [0.2, 0.05, 0.3], 0.05)  # upper lip
    lift += _bump(p, [0, MOUTH_Y - 0.06, 0.85], [0.18, 0.05, 0.3], 0.055)  # lower lip
    lift += _bump(p, [0, -0.78, 0.7], [0.16, 0.1, 0.3], 0.05)            # chin
    p[:, 2] += lift * front
    # The lips meet exactly on the mouth line across the mouth's width.
    mouth_band = (np.abs(p[:, 0]) < 0.2) & (p[:, 2] > 0.5)
    for sign, rows in ((1, ring(int(np.argmin(np.abs(v - (mouth_v + _LIP_GAP)))))),
                       (-1, ring(int(np.argmin(np.abs(v - (mouth_v - _LIP_GAP))))))):
        rows = rows[mouth_band[rows]]
        p[rows, 1] = MOUTH_Y + sign * 1e-4
    upper = (p[:, 1] >= MOUTH_Y) & (p[:, 2] > 0.4)
    lower = (p[:, 1] < MOUTH_Y) & (p[:, 2] > 0.4)
    colours = np.tile(SKIN, (len(p), 1))
    lip = np.exp(-(((p[:, 0]) / 0.2) ** 2 + ((p[:, 1] - MOUTH_Y) / 0.07) ** 2)) * (p[:, 2] > 0.6)
    colours += (np.array(LIP) - SKIN) * np.clip(1.6 * lip, 0, 1)[:, None]
    band = np.abs(p[:, 1] - MOUTH_Y) < 2e-4
    colours[band] = MOUTH
    return p, faces, colours, upper, lower


def viseme_actuations():
    """Return each viseme of the default map as muscle actuations (jaw in radians, others in head units)."""
    none = dict(jaw=0.0, orbicularis=0.0, pucker=0.0, zygomatic=0.0, risorius=0.0, levator=0.0, depressor=0.0,
                mentalis=0.0)
    return {
        "rest": dict(none),
        "bilabial": {**none, "orbicularis": 0.015, "mentalis": 0.01},
        "labiodental": {**none, "jaw": 0.05, "mentalis": 0.04, "levator": 0.02},
        "dental": {**none, "jaw": 0.1, "levator": 0.01},
        "alveolar": {**none, "jaw": 0.08, "risorius": 0.02},
        "postalveolar": {**none, "jaw": 0.08, "orbicularis": 0.03, "pucker": 0.05},
        "velar": {**none, "jaw": 0.14},
        "rounded": {**none, "jaw": 0.07, "orbicularis": 0.07, "pucker": 0.08},
        "spread": {**none, "jaw": 0.05, "zygomatic": 0.05, "risorius": 0.04},
        "open": {**none, "jaw": 0.3, "depressor": 0.02, "levator": 0.02},
    }


def apply_actuations(vertices, upper, lower, actuations):
    """Return the neutral mesh deformed by one viseme's actuations."""
    out = vertices.copy()
    mouth = np.array([0.0, MOUTH_Y, 0.86])
    near_mouth = np.exp(-((vertices[:, 0] / 0.45) ** 2 + ((vertices[:, 1] - MOUTH_Y) / 0.35) ** 2)) > 0.05
    a = actuations
    # Muscles first (on the neutral geometry), then the jaw carries the lower face.
    move = np.zeros_like(vertices)
    move += sphincter_muscle(vertices, centre=mouth, lx=0.3, ly=0.18, k=a["orbicularis"],
                             pucker=a["pucker"], mask=near_mouth)
    for side in (-1, 1):
        corner = mouth + [side * 0.16, 0, -0.04]
        move += linear_muscle(vertices, attachment=[side * 0.55, -0.05, 0.55], insertion=corner,
                              k=a["zygomatic"], mask=near_mouth)
        move += linear_muscle(vertices, attachment=[side * 0.62, MOUTH_Y, 0.45], insertion=corner,
                              k=a["risorius"], mask=near_mouth)
        move += linear_muscle(vertices, attachment=[side * 0.12, -0.15, 0.85],
                              insertion=mouth + [side * 0.06, 0.04, 0.0], k=a["levator"], mask=upper)
        move += linear_muscle(vertices, attachment=[side * 0.14, -0.8, 0.7],
                              insertion=mouth + [side * 0.07, -0.05, 0.0], k=a["depressor"], mask=lower)
    move += linear_muscle(vertices, attachment=[0.0, -0.75, 0.75], insertion=mouth + [0, -0.06, 0.02],
                          k=a["mentalis"], mask=lower)
    out += move
    # The jaw carries everything below the lips: across the mouth the weight
    # jumps at the lip discontinuity; beyond the corners, where the skin is
    # whole, it fades smoothly so the cheeks stretch instead of tearing.
    within_mouth = 1 - smoothstep((np.abs(vertices[:, 0]) - 0.12) / 0.1)
    below = (vertices[:, 1] < MOUTH_Y).astype(float)
    smooth = smoothstep((MOUTH_Y - vertices[:, 1] + 0.08) / 0.16)
    jaw_weight = within_mouth * below + (1 - within_mouth) * smooth
    jaw_weight *= smoothstep((vertices[:, 2] + 0.1) / 0.5) * (1 - smoothstep((np.abs(vertices[:, 0]) - 0.5) / 0.3))
    out += jaw_rotation(out, pivot=[0.0, -0.25, -0.25], angle=a["jaw"], weights=jaw_weight)
    return out
