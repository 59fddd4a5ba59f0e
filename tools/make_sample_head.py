"""Build the bundled sample head, sample_head/head.glb, byte for byte the same every run.

    python tools/make_sample_head.py [OUT.glb]

The neutral head and one morph target per viseme of the default map, each
made by the muscle model (imagehead.mesh.head).
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imagehead.mesh.gltf import write_glb  # noqa: E402
from imagehead.mesh.head import apply_actuations, head_mesh, viseme_actuations  # noqa: E402


def main(out=ROOT / "sample_head" / "head.glb"):
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    vertices, faces, colours, upper, lower = head_mesh()
    actuations = viseme_actuations()
    targets = np.array([apply_actuations(vertices, upper, lower, a) - vertices for a in actuations.values()])
    write_glb(out, vertices, faces, colours=colours, targets=targets, target_names=list(actuations))
    print(f"wrote {out}: {len(vertices)} vertices, {len(faces)} triangles, {len(targets)} visemes")


if __name__ == "__main__":
    main(*sys.argv[1:])
