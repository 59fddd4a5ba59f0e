"""The labelling tool: place and check landmarks on viseme photographs in the browser."""

from .checks import check_manifest
from .new_set import NoFaceWarning, detect_face, new_set, place_template
from .server import LabelServer, serve

__all__ = ["LabelServer", "NoFaceWarning", "check_manifest", "detect_face", "new_set", "place_template", "serve"]
