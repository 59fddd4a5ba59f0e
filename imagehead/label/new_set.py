"""Starting a viseme set from photographs: the template placed on each face."""

import json
import shutil
from pathlib import Path

import numpy as np

from .._io import write_text_atomic
from ..errors import InputError
from ..visemes import VISEME_SETS, load_visemes, sample_visemes_path
from ..visemes.images import image_size, read_image
from ..visemes.template import LANDMARKS

__all__ = ["detect_face", "place_template", "new_set"]

_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr"}


def detect_face(image):
    """Return the largest frontal face in an RGB float image, ``(x, y, w, h)``, or None.

    Uses the Haar cascade that ships inside OpenCV's wheel, so it runs offline.
    """
    import cv2

    grey = cv2.cvtColor(np.round(np.clip(image, 0, 1) * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    faces = cascade.detectMultiScale(grey, scaleFactor=1.1, minNeighbors=5,
                                     minSize=(max(24, grey.shape[1] // 8),) * 2)
    if len(faces) == 0:
        return None
    return tuple(int(v) for v in max(faces, key=lambda f: f[2] * f[3]))


def place_template(width, height, face=None):
    """Return the template's points (the sample face's rest pose) fitted to an image.

    The face box found by :func:`detect_face` on the sample face is mapped
    onto the detected box (scale and offset); with no face, the template is
    scaled to the image. Image-corner and edge anchors go to the image's own
    corners and edges.
    """
    sample = load_visemes(sample_visemes_path())
    points = sample.geometry(sample.rest).copy()
    reference = detect_face(sample.image(sample.rest)) or (0, 0, sample.width, sample.height)
    target = face or (0, 0, width, height)
    scale = np.array([target[2] / reference[2], target[3] / reference[3]])
    points = (points - reference[:2]) * scale + target[:2]
    anchors = {"corner_tl": (0, 0), "edge_top": (width / 2, 0), "corner_tr": (width, 0),
               "edge_right": (width, height / 2), "corner_br": (width, height), "edge_bottom": (width / 2, height),
               "corner_bl": (0, height), "edge_left": (0, height / 2)}
    names = [name for name, _, _ in LANDMARKS]
    for name, xy in anchors.items():
        points[names.index(name)] = xy
    return np.clip(points, 0, [width, height])


def new_set(directory, images):
    """Create `directory` with a manifest for `images`, the template placed on each.

    Labels come from the file names when they name visemes of the default set
    (``open.jpg``), else ``viseme_1``... The user then corrects the points
    and labels in the labelling page.

    Raises
    ------
    InputError
        If the directory already holds a manifest, an image is missing or not
        an image, or the images differ in size.
    """
    directory = Path(directory)
    if (directory / "visemes.json").exists():
        raise InputError(f"{str(directory)!r} already holds a viseme set; open it without --new")
    paths = [Path(p) for p in images]
    if len(paths) < 2:
        raise InputError("--new needs at least two images (one of them the rest pose)")
    for path in paths:
        if path.suffix.lower() not in _IMAGE_SUFFIXES:
            raise InputError(f"{str(path)!r} is not an image imagehead reads ({', '.join(sorted(_IMAGE_SUFFIXES))})")
        if not path.is_file():
            raise InputError(f"image {str(path)!r} does not exist")
    sizes = {image_size(p)[:2] for p in paths}
    if len(sizes) != 1:
        raise InputError(f"the images differ in size ({', '.join(f'{w}x{h}' for w, h in sorted(sizes))}); "
                         "crop them to one size first")
    (width, height), = sizes
    directory.mkdir(parents=True, exist_ok=True)
    known = set(VISEME_SETS["default"])
    visemes, used = [], set()
    # One face box for every image (found on the first): the fixed anchors
    # must be the same in all of them, and the head should not move between
    # the photographs anyway.
    face = detect_face(read_image(paths[0]))
    points = np.round(place_template(width, height, face), 2).tolist()
    for number, path in enumerate(paths, start=1):
        name = path.name
        if path.resolve().parent != directory.resolve():
            shutil.copyfile(path, directory / name)
        label = path.stem if path.stem in known and path.stem not in used else f"viseme_{number}"
        used.add(label)
        visemes.append({"label": label, "image": name, "points": [list(p) for p in points]})
    if not any(v["label"] == "rest" for v in visemes):
        visemes[0]["label"] = "rest"
    manifest = {"schema": "imagehead.visemes", "version": 1, "image_size": [width, height], "map": "default",
                "rest": "rest", "landmarks": [{"name": n, "group": g, "fixed": f} for n, g, f in LANDMARKS],
                "visemes": visemes}
    write_text_atomic(directory / "visemes.json", json.dumps(manifest, indent=1) + "\n")
    return directory / "visemes.json"
