"""Build the bundled sample head, sample_head/head.glb, byte for byte the same every run.

    python tools/make_sample_head.py [OUT.glb]

The neutral head (skin with lips and lids, eyeballs, teeth, tongue; one GLB
primitive per part, each with its material), one morph target per viseme of
the default map, each made by the muscle model, and the ``blink`` target
that shuts the eyes (imagehead.mesh.head). Normals are written for the base
and for every target, the outer surface's taken from it alone (as the
renderer shades it).
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imagehead.mesh._geometry import vertex_normals  # noqa: E402
from imagehead.mesh.gltf import write_glb  # noqa: E402
from imagehead.mesh.head import PARTS, apply_actuations, blink_displacement, head_mesh, viseme_actuations  # noqa: E402


def main(out=ROOT / "sample_head" / "head.glb"):
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    head = head_mesh()
    actuations = viseme_actuations()
    targets = [apply_actuations(head, a) - head.vertices for a in actuations.values()]
    targets.append(blink_displacement(head))
    targets = np.array(targets)
    outer = np.isin(head.parts, [PARTS.index("skin"), PARTS.index("lips")])
    normals = vertex_normals(head.vertices, head.faces, outer=outer)
    target_normals = np.array([vertex_normals(head.vertices + t, head.faces, outer=outer) - normals
                               for t in targets])
    write_glb(out, head.vertices, head.faces, colours=head.colours, targets=targets,
              target_names=[*actuations, "blink"], normals=normals, target_normals=target_normals,
              parts=head.parts, part_names=list(PARTS))
    print(f"wrote {out}: {len(head.vertices)} vertices, {len(head.faces)} triangles, {len(actuations)} visemes "
          "and a blink")


if __name__ == "__main__":
    main(*sys.argv[1:])
