"""Draw the bundled sample face, sample_visemes/, byte for byte the same every run.

    python tools/make_sample_visemes.py [OUT_DIR]

An illustrated frontal face at 512x512, one image per viseme of imagehead's
default map plus rest. Every image is drawn from its landmark positions: the
lip, jaw and cheek contours are splines through the landmarks, so the
manifest's points are exact ground truth, not estimates. Only the mouth,
lips, jaw and cheeks change between images; the rest of the head is drawn
from the fixed landmarks and fixed shapes.

Drawing is done at 3x and reduced with area averaging for anti-aliased edges.
Only OpenCV integer rasterisation, NumPy arithmetic and zlib-compressed PNG
are involved, so the bytes depend on nothing but the library versions.
"""

import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imagehead.visemes import save_visemes  # noqa: E402
from imagehead.visemes.template import EYELIDS, LANDMARKS, OPTIONAL_LANDMARKS  # noqa: E402

# The template and the eyelids (the face blinks with them and with the blink image).
DRAWN = (*LANDMARKS, *(entry for entry in OPTIONAL_LANDMARKS if entry[0] in EYELIDS))

SIZE = 512
SS = 3  # supersampling factor
CX = 256.0
LIP_Y = 362.0

# Per viseme: how the mouth is held. Distances in pixels at 512x512.
#   jaw: chin drop; width: outer mouth half-width; inner: inner opening
#   half-width; up/low: inner upper/lower lip distance above/below the lip
#   line; thick_up/thick_low: lip thickness at the middle; teeth_up/low:
#   how far the central teeth of each row stand out from the lip's inner
#   edge; tongue: what the tongue does; corner: mouth-corner lift; cheek:
#   cheek push outward.
# The teeth numbers are set so that the dark mouth area (pixels darker than
# half the rest lips' median luma, as tools/eval_grid.py counts them) rises
# with the inner-lip gap, up + low, over all ten: none between the closed
# lips of rest and bilabial, then labiodental < spread < alveolar < rounded
# < dental < postalveolar < velar < open. Check it after changing any of
# them. The open gap, 39 px, is 0.44 of the outer mouth width, as in a real
# /a/; its chin drops 30 px for the lower lip's 35 (was 36 for 44), which
# keeps opening the first component of the sample's shape model and
# rounding against spreading the second (tests/test_shape.py).
POSES = {
    "rest": dict(jaw=0, width=46, inner=41, up=0.75, low=0.75, thick_up=13, thick_low=15, teeth_up=0,
                 teeth_low=0, tongue=None, corner=0, cheek=0),
    "bilabial": dict(jaw=1, width=45, inner=40, up=0.75, low=0.75, thick_up=10, thick_low=11, teeth_up=0,
                     teeth_low=0, tongue=None, corner=-1, cheek=1),
    "labiodental": dict(jaw=6, width=47, inner=38, up=7, low=2, thick_up=13, thick_low=13, teeth_up=7,
                        teeth_low=0, tongue=None, corner=0, cheek=1, tuck=True),
    "dental": dict(jaw=10, width=47, inner=36, up=6, low=9, thick_up=12, thick_low=14, teeth_up=5,
                   teeth_low=4, tongue="tip", corner=0, cheek=1),
    "alveolar": dict(jaw=8, width=48, inner=37, up=5, low=7, thick_up=12, thick_low=14, teeth_up=4.5,
                     teeth_low=4.5, tongue="up", corner=1, cheek=2),
    "postalveolar": dict(jaw=8, width=38, inner=25, up=8, low=9, thick_up=15, thick_low=17, teeth_up=5,
                         teeth_low=4, tongue=None, corner=0, cheek=-2),
    "velar": dict(jaw=15, width=45, inner=35, up=7, low=15, thick_up=12, thick_low=14, teeth_up=6,
                  teeth_low=4, tongue="back", corner=0, cheek=0),
    "rounded": dict(jaw=9, width=29, inner=9, up=6, low=8, thick_up=16, thick_low=17, teeth_up=0,
                    teeth_low=0, tongue=None, corner=0, cheek=-5),
    "spread": dict(jaw=6, width=54, inner=47, up=5, low=6, thick_up=11, thick_low=12, teeth_up=6.5,
                   teeth_low=5.5, tongue="front", corner=3, cheek=4),
    "open": dict(jaw=30, width=44, inner=36, up=7, low=32, thick_up=11, thick_low=13, teeth_up=5,
                 teeth_low=3, tongue="low", corner=-1, cheek=-1),
    # Not a viseme: the rest pose with the eyes shut, for blinking.
    "blink": dict(jaw=0, width=46, inner=41, up=0.75, low=0.75, thick_up=13, thick_low=15, teeth_up=0,
                  teeth_low=0, tongue=None, corner=0, cheek=0, blink=True),
}

FIXED = {
    "temple_l": (118, 200), "temple_r": (394, 200), "cheekbone_l": (124, 272), "cheekbone_r": (388, 272),
    "eye_l_outer": (168, 216), "eye_l_inner": (226, 219), "eye_r_inner": (286, 219), "eye_r_outer": (344, 216),
    "brow_l": (196, 180), "brow_r": (316, 180),
    "nose_bridge": (256, 222), "nose_tip": (256, 294), "nostril_l": (235, 301), "nostril_r": (277, 301),
    "subnasale": (256, 311),
    "corner_tl": (0, 0), "edge_top": (256, 0), "corner_tr": (512, 0), "edge_right": (512, 256),
    "corner_br": (512, 512), "edge_bottom": (256, 512), "corner_bl": (0, 512), "edge_left": (0, 256),
}


def landmarks(pose):
    """Landmark positions (name -> (x, y)) of one pose."""
    p = dict(FIXED)
    jaw = pose["jaw"]
    p.update({
        "jaw_l_angle": (142, 338 + 0.10 * jaw), "jaw_r_angle": (370, 338 + 0.10 * jaw),
        "jaw_l_mid": (163 + 0.05 * jaw, 392 + 0.50 * jaw), "jaw_r_mid": (349 - 0.05 * jaw, 392 + 0.50 * jaw),
        "jaw_l_low": (204 + 0.10 * jaw, 428 + 0.85 * jaw), "jaw_r_low": (308 - 0.10 * jaw, 428 + 0.85 * jaw),
        "chin": (CX, 446 + jaw),
        "cheek_l": (183 - pose["cheek"], 330 + 0.2 * jaw), "cheek_r": (329 + pose["cheek"], 330 + 0.2 * jaw),
    })
    w, wi = pose["width"], pose["inner"]
    y0 = LIP_Y + 0.1 * jaw  # the lip line follows the jaw a little
    up, low = pose["up"], pose["low"]
    tu, tl = pose["thick_up"], pose["thick_low"]
    corner_y = y0 + 0.45 * (low - up) - pose["corner"]
    if pose.get("tuck"):
        low_outer_mid = y0 + low + 0.6 * tl  # lower lip rolled in under the upper teeth
    else:
        low_outer_mid = y0 + low + tl
    p.update({
        "mouth_corner_l": (CX - w, corner_y), "mouth_corner_r": (CX + w, corner_y),
        "upper_outer_l2": (CX - 0.68 * w, y0 - up - 0.62 * tu), "upper_outer_r2": (CX + 0.68 * w, y0 - up - 0.62 * tu),
        "upper_outer_l1": (CX - 0.27 * w, y0 - up - 1.12 * tu), "upper_outer_r1": (CX + 0.27 * w, y0 - up - 1.12 * tu),
        "upper_outer_mid": (CX, y0 - up - 0.92 * tu),
        "lower_outer_l2": (CX - 0.66 * w, y0 + low + 0.72 * tl), "lower_outer_r2": (CX + 0.66 * w, y0 + low + 0.72 * tl),
        "lower_outer_l1": (CX - 0.30 * w, low_outer_mid - 0.04 * tl),
        "lower_outer_r1": (CX + 0.30 * w, low_outer_mid - 0.04 * tl),
        "lower_outer_mid": (CX, low_outer_mid),
        "inner_corner_l": (CX - wi, corner_y), "inner_corner_r": (CX + wi, corner_y),
        "upper_inner_l": (CX - 0.55 * wi, y0 - 0.85 * up), "upper_inner_r": (CX + 0.55 * wi, y0 - 0.85 * up),
        "upper_inner_mid": (CX, y0 - up),
        "lower_inner_l": (CX - 0.55 * wi, y0 + 0.85 * low), "lower_inner_r": (CX + 0.55 * wi, y0 + 0.85 * low),
        "lower_inner_mid": (CX, y0 + low),
    })
    return {name: (round(float(x), 3), round(float(y), 3)) for name, (x, y) in p.items()}


# --- drawing helpers ----------------------------------------------------------

def spline(points, closed=False, samples=24, ends=None):
    """Catmull-Rom curve through `points` ((n, 2)), passing through each one.

    An open curve's end tangents come from `ends` (two phantom points) when
    given, else from reflecting the second and penultimate points.
    """
    pts = np.asarray(points, dtype=np.float64)
    if closed:
        ext = np.vstack([pts[-1:], pts, pts[:2]])
    elif ends is not None:
        ext = np.vstack([ends[0], pts, ends[1]])
    else:
        ext = np.vstack([2 * pts[:1] - pts[1:2], pts, 2 * pts[-1:] - pts[-2:-1]])
    n = len(pts) if closed else len(pts) - 1
    t = np.linspace(0, 1, samples, endpoint=False)[:, None]
    out = []
    for i in range(n):
        p0, p1, p2, p3 = ext[i], ext[i + 1], ext[i + 2], ext[i + 3]
        out.append(0.5 * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
                          + (-p0 + 3 * p1 - 3 * p2 + p3) * t ** 3))
    if not closed:
        out.append(pts[-1:])
    return np.vstack(out)


def mask_of(polygon):
    """Filled polygon as a float mask at the supersampled size."""
    m = np.zeros((SIZE * SS, SIZE * SS), np.uint8)
    cv2.fillPoly(m, [np.round(np.asarray(polygon) * SS * 16).astype(np.int32)], 255, cv2.LINE_AA, shift=4)
    return m.astype(np.float32) / 255.0


def stroke_mask(points, width):
    m = np.zeros((SIZE * SS, SIZE * SS), np.uint8)
    cv2.polylines(m, [np.round(np.asarray(points) * SS * 16).astype(np.int32)], False, 255,
                  max(1, int(round(width * SS))), cv2.LINE_AA, shift=4)
    return m.astype(np.float32) / 255.0


def soften(mask, radius):
    k = int(radius * SS) * 2 + 1
    return cv2.GaussianBlur(mask, (k, k), 0)


def paint(canvas, mask, colour):
    colour = np.asarray(colour, np.float32)
    if colour.ndim == 1:
        colour = colour[None, None, :]
    canvas *= 1.0 - mask[..., None]
    canvas += mask[..., None] * colour


_YY, _XX = np.mgrid[0:SIZE * SS, 0:SIZE * SS].astype(np.float32) / SS


def blob(cx, cy, rx, ry):
    """Soft elliptical falloff, 1 at the centre."""
    return np.exp(-(((_XX - cx) / rx) ** 2 + ((_YY - cy) / ry) ** 2)).astype(np.float32)


def hexrgb(h):
    return np.array([int(h[i:i + 2], 16) for i in (1, 3, 5)], np.float32) / 255.0


SKIN = hexrgb("#e8b493")
SKIN_DARK = hexrgb("#b97b5c")
LIP_UP = hexrgb("#b5525a")
LIP_LOW = hexrgb("#c9626a")
CAVITY = hexrgb("#2b0a0d")
TONGUE = hexrgb("#c4566a")
TOOTH = hexrgb("#f3efe6")
TOOTH_GAP = hexrgb("#bdb09f")
LIP_RIM = hexrgb("#7a3036")
LIP_CREASE = hexrgb("#6a262b")
HAIR = hexrgb("#3b2416")


# Front teeth from the midline outwards, one side: (outer edge, distance
# from the midline; how much of the tooth shows, as a share of the pose's
# teeth number; brightness). The rows end well inside the mouth corners
# (the arch turns back into the mouth there) and darken towards their ends,
# so the corners of parted lips show the dark inside of the cheeks. The
# third tooth is the canine, pointed.
UPPER_TEETH = ((8.5, 1.0, 1.0), (15.5, 0.94, 0.97), (21.5, 0.9, 0.92), (26.5, 0.8, 0.85), (30.5, 0.7, 0.77),
               (34.0, 0.6, 0.68))
LOWER_TEETH = ((5.5, 1.0, 0.95), (11.0, 0.97, 0.93), (16.5, 0.92, 0.88), (21.5, 0.84, 0.8), (26.0, 0.74, 0.72),
               (30.0, 0.62, 0.64))


def paint_teeth(canvas, clip, edge_y, show, teeth, upper):
    """Paint a row of teeth, seen only inside `clip` (a mask).

    `edge_y` is the lip's inner edge at the midline and `show` how many
    pixels of the central teeth stand out below it (upper row) or above it
    (lower row); their roots are behind the lip.
    """
    s = 1 if upper else -1
    root = edge_y - 8 * s
    if upper:  # in the shadow of the upper lip near the root
        colour = TOOTH[None, None] * (0.8 + 0.2 * np.clip((_YY - edge_y) / 2.5, 0, 1))[..., None]
    else:  # in the shadow of the upper teeth
        colour = TOOTH * 0.92
    x0 = 0.0
    for k, (x1, length, bright) in enumerate(teeth):
        tip = edge_y + s * show * length
        for side in (-1, 1):
            # The joint with the neighbours, grey, then the tooth.
            a, b = sorted((CX + side * x0, CX + side * x1))
            paint(canvas, mask_of([[a, root], [b, root], [b, tip], [a, tip]]) * clip, TOOTH_GAP * bright)
            a, b = a + 0.35, b - 0.35
            if k == 2:  # canine
                outline = [[a, root], [b, root], [b, tip - 1.4 * s], [0.5 * (a + b), tip], [a, tip - 1.4 * s]]
            else:
                c = min(1.0, 0.3 * (b - a))
                outline = [[a, root], [b, root], [b, tip - c * s], [b - c, tip], [a + c, tip], [a, tip - c * s]]
            paint(canvas, mask_of(outline) * clip, colour * bright)
        x0 = x1


def draw(pose):
    p = landmarks(pose)
    P = lambda *names: np.array([p[n] for n in names], np.float64)  # noqa: E731
    canvas = np.zeros((SIZE * SS, SIZE * SS, 3), np.float32)
    # Background: a cool vertical gradient with a soft glow behind the head.
    top, bottom = hexrgb("#c9d6df"), hexrgb("#7d93a3")
    canvas[:] = (top + (bottom - top) * (_YY / SIZE)[..., None])
    canvas += 0.08 * blob(256, 230, 260, 220)[..., None]

    # Shoulders and neck (behind the face, fixed).
    shirt = np.array([[40, 512], [70, 470], [170, 440], [342, 440], [442, 470], [472, 512]], float)
    paint(canvas, mask_of(spline(shirt, samples=8)), hexrgb("#3f5a75"))
    neck = np.array([[196, 380], [316, 380], [322, 470], [256, 492], [190, 470]], float)
    neck_mask = mask_of(spline(neck, closed=True, samples=10))
    paint(canvas, neck_mask, SKIN * 0.86)

    # Ears.
    for x, s in ((114, -1), (398, 1)):
        ear = spline(np.array([[x - 2 * s, 246], [x + 10 * s, 252], [x + 14 * s, 276], [x + 8 * s, 306],
                               [x - 4 * s, 318], [x - 8 * s, 290]]), closed=True, samples=12)
        paint(canvas, mask_of(ear), SKIN * 0.9)
        inner_ear = spline(np.array([[x + 2 * s, 258], [x + 8 * s, 276], [x + 3 * s, 300]]), samples=12)
        paint(canvas, soften(stroke_mask(inner_ear, 3), 2) * 0.45, SKIN_DARK)

    # Face outline through the fixed upper points and the jaw landmarks.
    # Two open splines so that the curve above the cheekbones never depends
    # on the moving jaw points: the fixed top of the head, and the jaw line.
    rest_angles = np.array([[142.0, 338.0], [370.0, 338.0]])
    top_curve = spline(np.vstack([P("cheekbone_l", "temple_l"), [[140, 130], [190, 92], [256, 80], [322, 92],
                                                                 [372, 130]], P("temple_r", "cheekbone_r")]),
                       ends=rest_angles)
    jaw_curve = spline(P("cheekbone_r", "jaw_r_angle", "jaw_r_mid", "jaw_r_low", "chin", "jaw_l_low", "jaw_l_mid",
                         "jaw_l_angle", "cheekbone_l"), ends=P("temple_r", "temple_l"))
    face_poly = np.vstack([top_curve, jaw_curve])
    face = mask_of(face_poly)
    # A shadow the jaw casts on the neck moves with the jaw.
    jaw_shadow = soften(mask_of(face_poly + [0, 9]), 7) * neck_mask * (1 - face)
    paint(canvas, jaw_shadow * 0.55, SKIN_DARK * 0.7)
    # Skin shading: darker towards the rim, light from the upper left.
    inside = cv2.distanceTransform((face > 0.5).astype(np.uint8), cv2.DIST_L2, 5) / SS
    rim = np.clip(inside / 45.0, 0, 1) ** 0.6
    light = 1.0 + 0.07 * ((256 - _XX) + (260 - _YY)) / 256
    skin = SKIN[None, None] * (0.80 + 0.20 * rim)[..., None] * light[..., None]
    cheek_glow = 0.10 * (blob(*p["cheek_l"], 30, 22) + blob(*p["cheek_r"], 30, 22))
    skin = skin * (1 - cheek_glow[..., None]) + cheek_glow[..., None] * hexrgb("#e58a80")
    paint(canvas, face, skin)

    # Hair cap (fixed).
    hair = np.array([[112, 230], [110, 150], [150, 86], [256, 58], [362, 86], [402, 150], [400, 230],
                     [384, 170], [340, 128], [256, 116], [172, 128], [128, 170]], float)
    hair_mask = mask_of(spline(hair, closed=True, samples=12))
    hair_shade = HAIR[None, None] * (1 + 0.5 * blob(200, 100, 70, 30))[..., None]
    paint(canvas, hair_mask, hair_shade)

    # Brows and eyes (fixed).
    for side, sgn in (("l", -1), ("r", 1)):
        bx, by = p[f"brow_{side}"]
        brow = spline(np.array([[bx - 32, by + (8 if sgn < 0 else 5)], [bx, by - 3],
                                [bx + 32, by + (5 if sgn < 0 else 8)]]), samples=16)
        paint(canvas, soften(stroke_mask(brow, 7), 1), HAIR * 1.2)
        outer, inner = np.array(p[f"eye_{side}_outer"]), np.array(p[f"eye_{side}_inner"])
        a, b = (outer, inner) if sgn < 0 else (inner, outer)
        mid = 0.5 * (a + b)
        upper = spline(np.array([a, mid + [0, -12], b]), samples=16)
        lower = spline(np.array([b, mid + [0, 8], a]), samples=16)
        eye_mask = mask_of(np.vstack([upper, lower]))
        # The lids' edges at the eye's middle (x of the mid point): the eyelid landmarks.
        p[f"eyelid_{side}_upper"] = tuple(upper[np.argmin(np.abs(upper[:, 0] - mid[0]))])
        p[f"eyelid_{side}_lower"] = tuple(lower[np.argmin(np.abs(lower[:, 0] - mid[0]))])
        if pose.get("blink"):
            # Shut: lid skin over the eye, the lashes along a line a little below the eye's middle.
            shut = spline(np.array([a, mid + [0, 5], b]), samples=16)
            paint(canvas, soften(eye_mask, 1.0), SKIN * 0.96)
            paint(canvas, stroke_mask(shut, 3.0), hexrgb("#2a1a14"))
            lid = spline(np.array([a + [0, -3], mid + [0, -9], b + [0, -3]]), samples=16)
            paint(canvas, soften(stroke_mask(lid, 2), 1.5) * 0.30, SKIN_DARK)
            line = shut[np.argmin(np.abs(shut[:, 0] - mid[0]))]
            p[f"eyelid_{side}_upper"] = (line[0], line[1] - 0.5)
            p[f"eyelid_{side}_lower"] = (line[0], line[1] + 0.5)
            continue
        paint(canvas, eye_mask, hexrgb("#f4f1ec"))
        iris = blob(mid[0], mid[1] - 1, 9.5, 9.5)
        paint(canvas, np.clip((iris - 0.35) * 8, 0, 1) * eye_mask, hexrgb("#4a6d8c"))
        paint(canvas, np.clip((blob(mid[0], mid[1] - 1, 4.5, 4.5) - 0.4) * 8, 0, 1) * eye_mask, hexrgb("#101418"))
        paint(canvas, np.clip((blob(mid[0] - 3, mid[1] - 4, 2.0, 2.0) - 0.4) * 6, 0, 1), hexrgb("#ffffff"))
        paint(canvas, stroke_mask(upper, 3.2), hexrgb("#2a1a14"))
        paint(canvas, stroke_mask(lower, 1.2) * 0.5, SKIN_DARK)
        lid = spline(np.array([a + [0, -4], mid + [0, -18], b + [0, -4]]), samples=16)
        paint(canvas, soften(stroke_mask(lid, 2), 1.5) * 0.35, SKIN_DARK)

    # Nose (fixed): a soft shadow down one side, nostrils, a lit tip.
    side_shadow = soften(stroke_mask(spline(np.array([[247, 236], [241, 268], [236, 290]]), samples=12), 9), 7)
    paint(canvas, side_shadow * 0.22, SKIN_DARK)
    paint(canvas, np.clip(blob(256, 290, 16, 10) * 0.35, 0, 1), hexrgb("#f6cdb0"))
    for side in ("l", "r"):
        nx, ny = p[f"nostril_{side}"]
        paint(canvas, np.clip((blob(nx + (4 if side == "l" else -4), ny + 3, 6, 3.2) - 0.3) * 2.5, 0, 1),
              hexrgb("#6b3a2c"))
        wing = spline(np.array([[nx - 4 if side == "l" else nx + 4, ny - 10], [nx, ny], [256, p["subnasale"][1]]]),
                      samples=12)
        paint(canvas, soften(stroke_mask(wing, 1.6), 1.2) * 0.3, SKIN_DARK)

    # Nasolabial folds follow the mouth corners and cheeks.
    for side in ("l", "r"):
        s = -1 if side == "l" else 1
        fold = spline(np.array([np.array(p[f"nostril_{side}"]) + [s * 10, -2],
                                0.5 * (np.array(p[f"nostril_{side}"]) + np.array(p[f"mouth_corner_{side}"]))
                                + [s * 12, 0],
                                np.array(p[f"mouth_corner_{side}"]) + [s * 9, 10]]), samples=16)
        paint(canvas, soften(stroke_mask(fold, 3), 4) * 0.14, SKIN_DARK)

    # The mouth: what shows through the lips' opening, back to front: the
    # dark inside of the mouth, the tongue, the two rows of teeth, and the
    # wet inner rim of the lips. The teeth are set back, narrower than the
    # opening, so an open mouth always shows dark between and beside them.
    inner = spline(P("inner_corner_l", "upper_inner_l", "upper_inner_mid", "upper_inner_r", "inner_corner_r",
                     "lower_inner_r", "lower_inner_mid", "lower_inner_l"), closed=True)
    cavity = mask_of(inner)
    up_y, low_y = p["upper_inner_mid"][1], p["lower_inner_mid"][1]
    gap = low_y - up_y
    depth = np.clip((_YY - up_y) / max(gap, 1.0), 0, 1)
    paint(canvas, cavity, CAVITY[None, None] * (0.7 + 0.6 * depth)[..., None])
    wi = pose["inner"]
    teeth_up, teeth_low = pose["teeth_up"], pose["teeth_low"]
    if pose["tongue"] == "low":  # lying on the floor of the mouth, behind the lower teeth
        tongue = np.clip((blob(CX, low_y - 2, wi * 0.8, 0.3 * gap) - 0.3) * 6, 0, 1)
        paint(canvas, tongue * cavity,
              TONGUE[None, None] * (0.75 + 0.3 * blob(CX - 6, low_y - 0.22 * gap, 18, 5))[..., None])
    elif pose["tongue"] == "back":  # its back raised against the soft palate, seen over the lower teeth
        tongue = np.clip((blob(CX, low_y + 1, wi * 0.8, 0.5 * gap) - 0.3) * 6, 0, 1)
        paint(canvas, tongue * cavity, TONGUE[None, None] * (0.62 + 0.2 * depth)[..., None])
    elif pose["tongue"] == "up":  # tip up at the ridge behind the upper teeth
        tongue = np.clip((blob(CX, up_y + teeth_up + 1, 13, 4) - 0.3) * 3, 0, 1)
        paint(canvas, tongue * cavity, TONGUE * 0.72)
    elif pose["tongue"] == "front":  # high and forward, its blade just over the lower teeth
        tongue = np.clip((blob(CX, low_y - teeth_low, wi * 0.55, 3) - 0.3) * 3, 0, 1)
        paint(canvas, tongue * cavity, TONGUE * 0.72)
    if teeth_low:
        paint_teeth(canvas, cavity, low_y, teeth_low, LOWER_TEETH, upper=False)
    if teeth_up and not pose.get("tuck"):
        paint_teeth(canvas, cavity, up_y, teeth_up, UPPER_TEETH, upper=True)
    if pose["tongue"] == "tip":  # between the teeth
        tip = np.clip((blob(CX, 0.5 * (up_y + low_y) + 1, 14, 4.5) - 0.3) * 3, 0, 1)
        paint(canvas, tip * np.clip(cavity * 3, 0, 1),
              TONGUE[None, None] * (0.9 + 0.2 * blob(CX - 4, up_y + 3, 8, 3))[..., None])
    # The inner rim of the lips, a dark red less dark than the mouth: all
    # that shows between closed lips, a thin edge round an open mouth.
    inside = cv2.distanceTransform((cavity > 0.5).astype(np.uint8), cv2.DIST_L2, 5) / SS
    paint(canvas, np.clip((1.25 - inside) / 0.45, 0, 1) * cavity, LIP_RIM)

    # Lips: between the outer and inner contours, shaded and lit.
    upper_outer = spline(P("mouth_corner_l", "upper_outer_l2", "upper_outer_l1", "upper_outer_mid",
                           "upper_outer_r1", "upper_outer_r2", "mouth_corner_r"))
    upper_inner = spline(P("inner_corner_r", "upper_inner_r", "upper_inner_mid", "upper_inner_l", "inner_corner_l"))
    lower_outer = spline(P("mouth_corner_r", "lower_outer_r2", "lower_outer_r1", "lower_outer_mid",
                           "lower_outer_l1", "lower_outer_l2", "mouth_corner_l"))
    lower_inner = spline(P("inner_corner_l", "lower_inner_l", "lower_inner_mid", "lower_inner_r", "inner_corner_r"))
    upper_lip = mask_of(np.vstack([upper_outer, upper_inner]))
    lower_lip = mask_of(np.vstack([lower_outer, lower_inner]))
    # Shadow under the lower lip, in the chin groove.
    groove = soften(mask_of(lower_outer + [0, 6]), 4) * (1 - lower_lip) * face
    paint(canvas, groove * 0.35, SKIN_DARK)
    low_top = p["lower_inner_mid"][1]
    lower_shade = 0.82 + 0.30 * blob(CX - 8, low_top + 0.45 * pose["thick_low"], 0.55 * pose["width"], 5)
    paint(canvas, lower_lip, LIP_LOW[None, None] * lower_shade[..., None])
    upper_shade = 0.78 + 0.18 * np.clip((_YY - (p["upper_outer_mid"][1])) / max(pose["thick_up"], 1), 0, 1)
    paint(canvas, upper_lip, LIP_UP[None, None] * upper_shade[..., None])
    if pose.get("tuck"):  # the upper teeth rest on the tucked-in lower lip
        paint_teeth(canvas, np.clip(cavity + lower_lip, 0, 1) * (1 - upper_lip), up_y, teeth_up, UPPER_TEETH,
                    upper=True)
    # Where the lips meet (or part), a dark line; a highlight on the lower lip.
    paint(canvas, soften(stroke_mask(upper_inner, 1.3), 0.6) * 0.55, LIP_CREASE)
    highlight = np.clip((blob(CX - 10, low_top + 0.42 * pose["thick_low"], 0.25 * pose["width"], 2.6) - 0.35) * 1.8, 0, 1)
    paint(canvas, highlight * lower_lip * 0.55, hexrgb("#f2b6b4"))
    # Philtrum.
    for dx in (-6, 6):
        ridge = np.array([[CX + dx * 0.6, p["subnasale"][1] + 3], [CX + dx, p["upper_outer_l1"][1] - 1]])
        paint(canvas, soften(stroke_mask(ridge, 3), 3) * 0.07, SKIN_DARK)

    image = cv2.resize(canvas, (SIZE, SIZE), interpolation=cv2.INTER_AREA)
    return np.round(np.clip(image, 0, 1) * 255).astype(np.uint8), p


def main(out_dir=ROOT / "sample_visemes"):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    visemes = []
    for label, pose in POSES.items():
        image, points = draw(pose)
        path = out_dir / f"{label}.png"
        # cv2 writes BGR; zlib level 9 and no metadata keep the bytes stable.
        cv2.imwrite(str(path), image[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
        visemes.append({"label": label, "image": path.name,
                        "points": [[round(float(v), 4) for v in points[name]] for name, _, _ in DRAWN]})
    manifest = {
        "schema": "imagehead.visemes", "version": 1, "image_size": [SIZE, SIZE], "map": "default",
        "rest": "rest",
        "about": "Illustrated sample face drawn by tools/make_sample_visemes.py; bring your own photographs.",
        "landmarks": [{"name": n, "group": g, "fixed": f} for n, g, f in DRAWN],
        "visemes": visemes,
    }
    save_visemes(manifest, out_dir)
    print(f"wrote {len(visemes)} visemes to {out_dir}")


if __name__ == "__main__":
    main(*sys.argv[1:])
