"""Viseme sets on disk: a ``visemes.json`` manifest beside its images.

Manifest (schema version 1)::

    {
      "schema": "imagehead.visemes", "version": 1,
      "image_size": [512, 512],                    # width, height in pixels
      "map": "default",                            # named phone->viseme map (see maps.py)
      "rest": "rest",                              # the viseme of silence
      "landmarks": [{"name": "chin", "group": "jaw", "fixed": false}, ...],
      "visemes": [
        {"label": "rest", "image": "rest.png",
         "points": [[x, y], ...],                  # one per landmark, in that order
         "phones": ["p", "b"],                     # optional: phones this viseme takes over
         "dominance": {"alpha": 1.0, "theta_back": 400.0, "theta_fwd": 400.0, "c": 2.0},  # optional
         "range": 0.05},                            # optional, constrained engine (std devs)
        ...
      ]
    }

Points are in pixels with the origin at the top-left corner of the top-left
pixel, x to the right, y down. ``dominance`` values are scalars or lists with
one value per shape component (thesis eq. 5.1).
"""

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..speech.phoneset import PHONES
from .images import image_bits, image_size, read_image
from .maps import MAPS, phone_to_viseme_map
from .template import GROUPS

__all__ = ["VisemeSet", "load_visemes", "sample_visemes_path", "SCHEMA", "SCHEMA_VERSION",
           "COINCIDENT_PX", "DOMINANCE_KEYS"]

SCHEMA = "imagehead.visemes"
SCHEMA_VERSION = 1
COINCIDENT_PX = 0.5
"""Two landmarks of one image closer than this (pixels) are coincident: no warp can separate them."""
FIXED_TOLERANCE_PX = 0.5
DOMINANCE_KEYS = ("alpha", "theta_back", "theta_fwd", "c")


@dataclass(frozen=True, eq=False)
class VisemeSet:
    """A labelled set of viseme images of one face.

    Attributes
    ----------
    root : pathlib.Path
        The directory holding the manifest and images.
    width, height : int
        Image size in pixels, the same for every image.
    names : tuple of str
        Landmark names, in the order of every viseme's points.
    groups : tuple of str
        Each landmark's group (see :data:`imagehead.visemes.GROUPS`).
    fixed : (n_landmarks,) bool ndarray
        Anchors that stay put in every image.
    labels : tuple of str
        Viseme labels, in manifest order.
    points : (n_visemes, n_landmarks, 2) float ndarray
        Landmark positions of each viseme, pixels.
    images : tuple of pathlib.Path
        Each viseme's image file.
    phone_map : dict of str to str
        Phone name to viseme label, for every phone of imagehead's set.
    dominance : dict of str to dict
        Per viseme label, the manifest's dominance overrides (may be empty).
    ranges : dict of str to float or ndarray
        Per viseme label, the manifest's range half-width for the
        constrained engine, in standard deviations of each shape component.
    rest : str
        Label of the rest pose, used for silence.
    map_name : str
        The named map the phone map starts from.
    """

    root: Path
    width: int
    height: int
    names: tuple
    groups: tuple
    fixed: np.ndarray
    labels: tuple
    points: np.ndarray
    images: tuple
    phone_map: dict
    dominance: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)
    rest: str = "rest"
    map_name: str = "default"

    def index(self, label):
        """Return the position of viseme `label` in :attr:`labels`.

        Raises
        ------
        InputError
            If the set has no such viseme.
        """
        try:
            return self.labels.index(label)
        except ValueError:
            raise InputError(
                f"viseme set {str(self.root)!r} has no viseme {label!r}; it has {', '.join(self.labels)}"
            ) from None

    def geometry(self, label):
        """Return the ``(n_landmarks, 2)`` landmark positions of viseme `label`."""
        return self.points[self.index(label)]

    def image(self, label):
        """Read viseme `label`'s image as ``(height, width, 3)`` float32 in [0, 1]."""
        return read_image(self.images[self.index(label)])

    def bits(self, label):
        """Bits per channel of viseme `label`'s image file (8 for ordinary PNG/JPEG)."""
        return image_bits(self.images[self.index(label)])

    def viseme_of(self, phone):
        """Return the label of the viseme that shows `phone`."""
        return self.phone_map[phone]

    def __len__(self):
        return len(self.labels)

    def __repr__(self):
        return (f"<VisemeSet {str(self.root)!r}: {len(self.labels)} visemes, {len(self.names)} landmarks, "
                f"{self.width}x{self.height}>")


def sample_visemes_path():
    """Return the directory of the bundled sample face."""
    package = Path(__file__).resolve().parents[1]
    installed = package / "sample_visemes"  # pip installs it inside the package
    if (installed / "visemes.json").is_file():
        return installed
    # Running from a source checkout: the folder at the top of the repository.
    return package.parent / "sample_visemes"


def _fail(where, message):
    raise InputError(f"{where}: {message}")


def _number(value, where, what):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(where, f"{what} must be a finite number, got {value!r}")
    return float(value)


def _parse_dominance(spec, where):
    if not isinstance(spec, dict):
        _fail(where, f"'dominance' must be an object with keys {', '.join(DOMINANCE_KEYS)}")
    unknown = sorted(set(spec) - set(DOMINANCE_KEYS))
    if unknown:
        _fail(where, f"unknown dominance keys {unknown}; known: {', '.join(DOMINANCE_KEYS)}")
    parsed = {}
    for key, value in spec.items():
        values = value if isinstance(value, list) else [value]
        if not values:
            _fail(where, f"dominance {key} is an empty list")
        numbers = [_number(v, where, f"dominance {key}") for v in values]
        if key == "alpha" and any(v <= 0 for v in numbers):
            _fail(where, f"dominance alpha must be > 0, got {value!r}")
        if key in ("theta_back", "theta_fwd") and any(v < 0 for v in numbers):
            _fail(where, f"dominance {key} must be >= 0, got {value!r}")
        if key == "c" and any(v <= 0 for v in numbers):
            _fail(where, f"dominance c must be > 0, got {value!r}")
        parsed[key] = numbers[0] if not isinstance(value, list) else np.array(numbers)
    return parsed


def load_visemes(path=None):
    """Load and validate a viseme set.

    Parameters
    ----------
    path : str or os.PathLike, optional
        The set's directory (or its ``visemes.json``). Default: the bundled
        sample face.

    Returns
    -------
    VisemeSet

    Raises
    ------
    InputError
        Naming exactly what is wrong: a missing or unreadable manifest or
        image, a newer schema, images of different sizes, a wrong point
        count, a point outside the image, coincident landmarks, a fixed
        landmark that moves, duplicate labels or landmark names, phones
        mapped to unknown visemes, fewer than two visemes.
    """
    root = Path(path) if path is not None else sample_visemes_path()
    manifest = root / "visemes.json" if root.is_dir() or root.suffix != ".json" else root
    root = manifest.parent
    where = str(manifest)
    if not root.is_dir():
        raise InputError(f"viseme set {str(root)!r} is not a directory")
    try:
        data = json.loads(manifest.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise InputError(f"{str(root)!r} is not a viseme set: it has no visemes.json") from None
    except UnicodeDecodeError:
        raise InputError(f"{where}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        _fail(where, "the manifest must be a JSON object")
    if data.get("schema") != SCHEMA:
        _fail(where, f"'schema' must be {SCHEMA!r}, got {data.get('schema')!r}")
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        _fail(where, f"'version' must be an integer, got {version!r}")
    if version > SCHEMA_VERSION:
        _fail(where, f"schema version {version} is newer than this imagehead reads ({SCHEMA_VERSION}); "
                     "upgrade imagehead")

    size = data.get("image_size")
    if (not isinstance(size, list) or len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
        _fail(where, f"'image_size' must be [width, height] in pixels, got {size!r}")
    width, height = size

    landmarks = data.get("landmarks")
    if not isinstance(landmarks, list) or not landmarks:
        _fail(where, "'landmarks' must be a non-empty list")
    names, groups, fixed = [], [], []
    for i, entry in enumerate(landmarks):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str) or not entry["name"]:
            _fail(where, f"landmark {i + 1} must be an object with a 'name'")
        name = entry["name"]
        if name in names:
            _fail(where, f"duplicate landmark name {name!r}")
        group = entry.get("group", "anchor" if entry.get("fixed") else "jaw")
        if group not in GROUPS:
            _fail(where, f"landmark {name!r} has unknown group {group!r}; known: {', '.join(GROUPS)}")
        if not isinstance(entry.get("fixed", False), bool):
            _fail(where, f"landmark {name!r}: 'fixed' must be true or false")
        names.append(name)
        groups.append(group)
        fixed.append(entry.get("fixed", False))
    fixed = np.array(fixed, dtype=bool)

    visemes = data.get("visemes")
    if not isinstance(visemes, list):
        _fail(where, "'visemes' must be a list")
    if len(visemes) < 2:
        _fail(where, f"a viseme set needs at least two visemes, this one has {len(visemes)}")
    labels, points, images, overrides, dominance, ranges = [], [], [], {}, {}, {}
    for i, entry in enumerate(visemes):
        if not isinstance(entry, dict) or not isinstance(entry.get("label"), str) or not entry["label"]:
            _fail(where, f"viseme {i + 1} must be an object with a 'label'")
        label = entry["label"]
        at = f"{where}, viseme {label!r}"
        if label in labels:
            _fail(where, f"duplicate viseme label {label!r}")
        image = entry.get("image")
        if not isinstance(image, str) or not image:
            _fail(at, "needs an 'image' file name")
        image_path = (root / image)
        if not image_path.is_file():
            _fail(at, f"image {image!r} does not exist in {str(root)!r}")
        w, h, _ = image_size(image_path)
        if (w, h) != (width, height):
            _fail(at, f"image {image!r} is {w}x{h}, but image_size is {width}x{height} "
                      "(all images of a set must have one size)")
        pts = entry.get("points")
        if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) == 2 for p in pts):
            _fail(at, "'points' must be a list of [x, y] pairs")
        if len(pts) != len(names):
            _fail(at, f"has {len(pts)} points; the landmark list has {len(names)}")
        xy = np.array([[_number(v, at, "a point coordinate") for v in p] for p in pts])
        outside = np.nonzero((xy[:, 0] < 0) | (xy[:, 0] > width) | (xy[:, 1] < 0) | (xy[:, 1] > height))[0]
        if len(outside):
            k = outside[0]
            _fail(at, f"landmark {names[k]!r} at ({xy[k, 0]:g}, {xy[k, 1]:g}) is outside the "
                      f"{width}x{height} image")
        distances = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        distances[np.diag_indices(len(names))] = np.inf
        a, b = np.unravel_index(np.argmin(distances), distances.shape)
        if distances[a, b] < COINCIDENT_PX:
            _fail(at, f"landmarks {names[min(a, b)]!r} and {names[max(a, b)]!r} coincide "
                      f"({distances[a, b]:.2f} px apart; they must be at least {COINCIDENT_PX} px apart)")
        for phone in entry.get("phones", []):
            if phone not in PHONES:
                _fail(at, f"'phones' lists {phone!r}, which is not a phone of imagehead's set")
            if phone in overrides:
                _fail(where, f"phone {phone!r} is claimed by both {overrides[phone]!r} and {label!r}")
            overrides[phone] = label
        if "dominance" in entry:
            dominance[label] = _parse_dominance(entry["dominance"], at)
        if "range" in entry:
            spec = entry["range"] if isinstance(entry["range"], list) else [entry["range"]]
            widths = [_number(v, at, "range") for v in spec]
            if not widths or any(v < 0 for v in widths):
                _fail(at, f"'range' must be one or more numbers >= 0 (standard deviations), got {entry['range']!r}")
            ranges[label] = widths[0] if not isinstance(entry["range"], list) else np.array(widths)
        labels.append(label)
        points.append(xy)
        images.append(image_path)
    points = np.array(points)
    if fixed.any():
        spread = np.max(np.hypot(*(points[:, fixed] - points[:1, fixed]).transpose(2, 0, 1)), axis=0)
        moving = np.nonzero(spread > FIXED_TOLERANCE_PX)[0]
        if len(moving):
            k = np.nonzero(fixed)[0][moving[0]]
            _fail(where, f"fixed landmark {names[k]!r} moves by {spread[moving[0]]:.2f} px between visemes; "
                         "fixed points must be at the same place in every image (or mark it not fixed)")

    map_name = data.get("map", "default")
    if map_name not in MAPS:
        _fail(where, f"unknown 'map' {map_name!r}; known: {', '.join(MAPS)}")
    extra = data.get("phone_map", {})
    if not isinstance(extra, dict):
        _fail(where, "'phone_map' must be an object of phone to viseme label")
    for phone, label in extra.items():
        if phone in overrides and overrides[phone] != label:
            _fail(where, f"phone {phone!r} is mapped to {label!r} in 'phone_map' but claimed by {overrides[phone]!r}")
    phone_map = phone_to_viseme_map(map_name, {**extra, **overrides})
    rest = data.get("rest", "rest" if "rest" in labels else phone_map["sil"])
    if rest not in labels:
        _fail(where, f"the rest viseme {rest!r} is not among the visemes ({', '.join(labels)})")
    phone_map["sil"] = phone_map["sp"] = rest
    for phone, label in {**extra, **overrides}.items():
        if label not in labels:
            _fail(where, f"phone {phone!r} is mapped to viseme {label!r}, which the set does not have")
    points.flags.writeable = False
    fixed.flags.writeable = False
    return VisemeSet(root=root, width=width, height=height, names=tuple(names), groups=tuple(groups),
                     fixed=fixed, labels=tuple(labels), points=points, images=tuple(images),
                     phone_map=phone_map, dominance=dominance, ranges=ranges, rest=rest, map_name=map_name)
