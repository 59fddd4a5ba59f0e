"""Live checks of a viseme set being labelled: what the page shows beside the image."""

import numpy as np

from ..errors import InputError
from ..visemes.template import CONTOURS
from ..visemes.vset import COINCIDENT_PX

__all__ = ["check_manifest", "crossings"]


def _segments_cross(p1, p2, p3, p4):
    """Whether segments p1-p2 and p3-p4 properly intersect."""
    def side(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return side(p1, p2, p3) * side(p1, p2, p4) < 0 and side(p3, p4, p1) * side(p3, p4, p2) < 0


def crossings(polyline):
    """Pairs of non-adjacent segments of a closed or open polyline that cross (a contour that folds)."""
    points = np.asarray(polyline, dtype=np.float64)
    closed = np.array_equal(points[0], points[-1])
    segments = list(zip(points[:-1], points[1:], strict=True))
    found = []
    for i in range(len(segments)):
        for j in range(i + 2, len(segments)):
            if closed and i == 0 and j == len(segments) - 1:
                continue
            if _segments_cross(*segments[i], *segments[j]):
                found.append((i, j))
    return found


def _inside(point, polygon):
    import cv2

    return cv2.pointPolygonTest(np.asarray(polygon, np.float32).reshape(-1, 1, 2), tuple(map(float, point)), False) >= 0


def check_manifest(root, data):
    """Check a manifest the way the loader would, plus shape checks a labeller needs.

    Returns
    -------
    report : dict
        ``problems``: a list of ``{"viseme", "message"}``; ``variance``: each
        shape component's share (empty when the set cannot be modelled);
        ``loads``: whether :func:`imagehead.visemes.load_visemes` accepts it.
    """
    problems = []
    names = [entry.get("name") for entry in data.get("landmarks", [])]
    size = data.get("image_size") or [0, 0]
    index = {name: i for i, name in enumerate(names)}
    for entry in data.get("visemes", []):
        label = entry.get("label", "?")
        points = np.asarray(entry.get("points", []), dtype=np.float64).reshape(-1, 2)
        if len(points) != len(names):
            problems.append({"viseme": label, "message": f"{len(points)} points for {len(names)} landmarks"})
            continue
        for name, (x, y) in zip(names, points, strict=True):
            if not (0 <= x <= size[0] and 0 <= y <= size[1]):
                problems.append({"viseme": label, "message": f"{name} is outside the image"})
        d = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1)) + np.eye(len(points)) * 1e9
        for a, b in zip(*np.nonzero(np.triu(d < COINCIDENT_PX)), strict=True):
            problems.append({"viseme": label, "message": f"{names[a]} and {names[b]} coincide"})
        for contour, members in CONTOURS.items():
            if all(m in index for m in members) and crossings(points[[index[m] for m in members]]):
                problems.append({"viseme": label, "message": f"the {contour.replace('_', ' ')} contour folds"})
        inner, outer = CONTOURS["inner_lip"], CONTOURS["outer_lip"]
        if all(m in index for m in inner + outer):
            polygon = points[[index[m] for m in outer]]
            outside = [m for m in inner[:-1] if not _inside(points[index[m]], polygon)]
            if outside:
                message = f"inner lip crosses the outer lip at {', '.join(outside)}"
                problems.append({"viseme": label, "message": message})
    report = {"problems": problems, "variance": [], "loads": False}
    from ..animate import shape_model
    from ..visemes import load_visemes

    try:
        visemes = load_visemes(root)
        model = shape_model(visemes)
        report["variance"] = [round(float(v), 4) for v in model.explained_variance_ratio]
        report["loads"] = True
    except InputError as exc:
        problems.append({"viseme": "", "message": str(exc).splitlines()[0].split(": ", 1)[-1]})
    return report
