"""The default landmark template: named points, their groups, and contours.

The sample face is labelled with exactly these points, and the labelling tool
places them on a new photograph. Groups say what a point follows: anchors
(image corners and edge midpoints) and the upper face (outline at the temples
and cheekbones, eyes, brows, nose) are fixed, so warps keep the head and the
background still; the jaw, cheeks and lips move.

Optional landmarks, not in the default template, may be added to a set's
manifest: ``upper_teeth`` and ``lower_teeth`` (group ``"teeth"``, not fixed),
the cutting edges of the upper and lower incisors at the middle of the mouth.
Where a set has them, the mouth interior can place the teeth by them (the
upper teeth move with the skull, the lower with the jaw); a set without them
works as before. And the eyelids: ``eyelid_l_upper``, ``eyelid_l_lower``,
``eyelid_r_upper``, ``eyelid_r_lower`` (group ``"eyelid"``, not fixed), the
middle of each lid's edge; with them the face blinks (see
:mod:`imagehead.liveliness`). See :data:`OPTIONAL_LANDMARKS`.

Non-speech images (:data:`NON_SPEECH`) may join a set's visemes: ``blink``,
the rest image with the eyes shut. No phone maps to them and the shape model
leaves them out; the renderer draws blinks from them.

Left and right are the image's (the viewer's), not the subject's.
"""

__all__ = ["LANDMARKS", "OPTIONAL_LANDMARKS", "GROUPS", "CONTOURS", "NON_SPEECH", "EYELIDS", "landmark_names"]

GROUPS = ("anchor", "outline", "eye", "brow", "nose", "jaw", "cheek", "outer_lip", "inner_lip", "teeth", "eyelid")
"""Landmark groups a viseme set may use (``"teeth"`` and ``"eyelid"`` for the optional :data:`OPTIONAL_LANDMARKS`)."""

LANDMARKS = (
    # (name, group, fixed)
    ("corner_tl", "anchor", True), ("edge_top", "anchor", True), ("corner_tr", "anchor", True),
    ("edge_right", "anchor", True), ("corner_br", "anchor", True), ("edge_bottom", "anchor", True),
    ("corner_bl", "anchor", True), ("edge_left", "anchor", True),
    ("temple_l", "outline", True), ("temple_r", "outline", True),
    ("cheekbone_l", "outline", True), ("cheekbone_r", "outline", True),
    ("eye_l_outer", "eye", True), ("eye_l_inner", "eye", True),
    ("eye_r_inner", "eye", True), ("eye_r_outer", "eye", True),
    ("brow_l", "brow", True), ("brow_r", "brow", True),
    ("nose_bridge", "nose", True), ("nose_tip", "nose", True), ("nostril_l", "nose", True),
    ("nostril_r", "nose", True), ("subnasale", "nose", True),
    ("jaw_l_angle", "jaw", False), ("jaw_l_mid", "jaw", False), ("jaw_l_low", "jaw", False),
    ("chin", "jaw", False), ("jaw_r_low", "jaw", False), ("jaw_r_mid", "jaw", False),
    ("jaw_r_angle", "jaw", False),
    ("cheek_l", "cheek", False), ("cheek_r", "cheek", False),
    ("mouth_corner_l", "outer_lip", False), ("upper_outer_l2", "outer_lip", False),
    ("upper_outer_l1", "outer_lip", False), ("upper_outer_mid", "outer_lip", False),
    ("upper_outer_r1", "outer_lip", False), ("upper_outer_r2", "outer_lip", False),
    ("mouth_corner_r", "outer_lip", False), ("lower_outer_r2", "outer_lip", False),
    ("lower_outer_r1", "outer_lip", False), ("lower_outer_mid", "outer_lip", False),
    ("lower_outer_l1", "outer_lip", False), ("lower_outer_l2", "outer_lip", False),
    ("inner_corner_l", "inner_lip", False), ("upper_inner_l", "inner_lip", False),
    ("upper_inner_mid", "inner_lip", False), ("upper_inner_r", "inner_lip", False),
    ("inner_corner_r", "inner_lip", False), ("lower_inner_r", "inner_lip", False),
    ("lower_inner_mid", "inner_lip", False), ("lower_inner_l", "inner_lip", False),
)
"""tuple of (name, group, fixed): the default template, 52 points."""

EYELIDS = ("eyelid_l_upper", "eyelid_l_lower", "eyelid_r_upper", "eyelid_r_lower")
"""The middle of each eyelid's edge, upper and lower, per eye (left is the image's)."""

OPTIONAL_LANDMARKS = (
    ("upper_teeth", "teeth", False),  # cutting edge of the upper incisors, at the mouth's middle
    ("lower_teeth", "teeth", False),  # cutting edge of the lower incisors, at the mouth's middle
    *((name, "eyelid", False) for name in EYELIDS),
)
"""tuple of (name, group, fixed): landmarks a set may add to the template (not fixed: the teeth are
hidden behind closed lips and the lower teeth move with the jaw; the lids close in a blink)."""

NON_SPEECH = ("blink",)
"""Labels of a set's images that are not visemes: no phone maps to them, the shape model leaves them out."""

CONTOURS = {
    "outer_lip": ("mouth_corner_l", "upper_outer_l2", "upper_outer_l1", "upper_outer_mid", "upper_outer_r1",
                  "upper_outer_r2", "mouth_corner_r", "lower_outer_r2", "lower_outer_r1", "lower_outer_mid",
                  "lower_outer_l1", "lower_outer_l2", "mouth_corner_l"),
    "inner_lip": ("inner_corner_l", "upper_inner_l", "upper_inner_mid", "upper_inner_r", "inner_corner_r",
                  "lower_inner_r", "lower_inner_mid", "lower_inner_l", "inner_corner_l"),
    "jaw": ("temple_l", "cheekbone_l", "jaw_l_angle", "jaw_l_mid", "jaw_l_low", "chin", "jaw_r_low",
            "jaw_r_mid", "jaw_r_angle", "cheekbone_r", "temple_r"),
    "nose": ("nose_bridge", "nose_tip", "subnasale"),
    "nostrils": ("nostril_l", "subnasale", "nostril_r"),
    "eye_l": ("eye_l_outer", "eye_l_inner"),
    "eye_r": ("eye_r_inner", "eye_r_outer"),
}
"""dict of str to tuple: named polylines through the template's points, for drawing."""


def landmark_names():
    """Return the template's landmark names in order."""
    return tuple(name for name, _, _ in LANDMARKS)
