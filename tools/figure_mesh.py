"""Draw docs/mesh_visemes.png: the sample head at rest, an open vowel, a rounded vowel, a bilabial and a blink.

    python tools/figure_mesh.py [OUT.png]
"""

import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imagehead  # noqa: E402
from imagehead.mesh import MeshRenderer, load_mesh_visemes  # noqa: E402

SHOWN = ("rest", "open", "rounded", "bilabial", "blink")


def main(out=ROOT / "docs" / "mesh_visemes.png"):
    head = load_mesh_visemes()
    renderer = MeshRenderer(head, imagehead.shape_model(head))
    tiles = []
    for name in SHOWN:
        vertices = head.full(head.geometry("rest")) + head.blink if name == "blink" else head.full(head.geometry(name))
        tile = np.ascontiguousarray(renderer.render(vertices))
        cv2.putText(tile, name, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(str(out), np.concatenate(tiles, axis=1)[..., ::-1])
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
