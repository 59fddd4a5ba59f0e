"""Viseme sets: labelled images of one face, and the phone-to-viseme maps."""

from .images import image_size, read_image, write_image
from .maps import MAPS, VISEME_SETS, default_viseme, phone_to_viseme_map
from .template import CONTOURS, GROUPS, LANDMARKS, landmark_names
from .vset import (
    SCHEMA,
    SCHEMA_VERSION,
    VisemeSet,
    load_visemes,
    read_manifest,
    sample_visemes_path,
    save_visemes,
    validate_manifest,
)

__all__ = ["CONTOURS", "GROUPS", "LANDMARKS", "MAPS", "SCHEMA", "SCHEMA_VERSION", "VISEME_SETS", "VisemeSet",
           "default_viseme", "image_size", "landmark_names", "load_visemes", "phone_to_viseme_map",
           "read_image", "read_manifest", "sample_visemes_path", "save_visemes", "validate_manifest",
           "write_image"]
