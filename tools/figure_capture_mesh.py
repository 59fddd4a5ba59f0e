"""Draw docs/capture_mesh.png: a captured speaker's 2D visemes (top) and their 3D head at the same visemes (bottom).

    python tools/figure_capture_mesh.py [CAPTURE_DIR] [OUT.png]

Without CAPTURE_DIR, the two GRID clips in ../shared/data/grid are captured
into a temporary folder first (``imagehead capture``, the capture extra).
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imagehead  # noqa: E402
from imagehead.mesh import MeshRenderer, load_mesh_visemes  # noqa: E402

GRID = ROOT.parent / "shared" / "data" / "grid"
CLIPS = {"swwp2s": "set white with p two soon", "pwij3p": "place white in j three please"}
SHOWN = ("rest", "open", "rounded", "bilabial")
TILE = 300


def capture_grid(out):
    args = [sys.executable, "-m", "imagehead", "capture", *[str(GRID / f"{clip}.mpg") for clip in CLIPS]]
    for text in CLIPS.values():
        args += ["--text", text]
    subprocess.run([*args, "-o", str(out)], check=True)
    return out


def _fit(image):
    """Scale a picture to the tile's height and crop or pad it to the tile's width."""
    h, w = image.shape[:2]
    image = cv2.resize(image, (int(round(w * TILE / h)), TILE), interpolation=cv2.INTER_CUBIC)
    pad = (TILE - image.shape[1]) // 2
    if pad < 0:
        return image[:, -pad:-pad + TILE]
    return cv2.copyMakeBorder(image, 0, 0, pad, TILE - image.shape[1] - pad, cv2.BORDER_CONSTANT, value=(255,) * 3)


def main(directory=None, out=ROOT / "docs" / "capture_mesh.png"):
    with tempfile.TemporaryDirectory() as scratch:
        directory = Path(directory) if directory else capture_grid(Path(scratch) / "speaker")
        head = load_mesh_visemes(directory / "face.glb")
        photos = imagehead.load_visemes(directory)
        renderer = MeshRenderer(head, imagehead.shape_model(head))
        top = [_fit(np.round(photos.image(label)[..., :3] * 255).astype(np.uint8)) for label in SHOWN]
        bottom = [cv2.resize(renderer.render(head.full(head.geometry(label)))[16:496, 16:496], (TILE, TILE),
                             interpolation=cv2.INTER_AREA) for label in SHOWN]
    rows = [np.hstack([np.pad(t, ((4, 4), (4, 4), (0, 0)), constant_values=255) for t in row]) for row in (top, bottom)]
    header = np.full((34, rows[0].shape[1], 3), 255, np.uint8)
    for k, label in enumerate(SHOWN):
        cv2.putText(header, label, (k * (TILE + 8) + 12, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.75, (30, 30, 30), 2,
                    cv2.LINE_AA)
    cv2.imwrite(str(out), np.vstack([header, *rows])[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
