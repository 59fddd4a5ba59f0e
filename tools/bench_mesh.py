"""Benchmark of the 3D mode's renderer and exports (run on demand).

    python tools/bench_mesh.py

Frames per second of rendering the sample head at 512x512 with the z-buffer
and per-pixel shading (imagehead.mesh.raster), best of three passes over
its visemes (the machine may be shared): through MeshRenderer, as the 3D
mode renders (normals recomputed only where the mesh moves; the figure
issue 19 asks to keep at or above 22 frames/s), and render_mesh alone on
the same meshes (every normal computed each frame); the painter's rasteriser it
replaced (flat colour per triangle, OpenCV fills sorted by depth, 2x
supersampled) on the same mesh for comparison, whose figure on the earlier
9600-triangle head was 22.6 ms a frame (44 frames/s); and the GLB export time.
"""

import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imagehead  # noqa: E402
from imagehead.mesh import Camera, MeshRenderer, load_mesh_visemes, render_mesh  # noqa: E402
from imagehead.mesh.raster import vertex_normals  # noqa: E402


def painter(vertices, faces, colours, camera):
    """The earlier renderer: per-vertex Lambert averaged per face, sorted far to near, filled by OpenCV at 2x."""
    s = 2
    canvas = np.empty((camera.height * s, camera.width * s, 3), np.uint8)
    canvas[:] = 200
    xy, depth = camera.project(vertices)
    tri = xy[faces] * s
    area = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
            - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))
    light = np.array([-0.4, 0.5, 0.75]) / np.linalg.norm([-0.4, 0.5, 0.75])
    shade = 0.35 + 0.65 * np.clip(vertex_normals(vertices, faces) @ light, 0, 1)
    rgb = np.round(np.clip((colours * shade[:, None])[faces].mean(axis=1), 0, 1) * 255).astype(int)
    visible = np.flatnonzero(area < 0)
    order = visible[np.argsort(-depth[faces].mean(axis=1)[visible], kind="stable")]
    fixed = np.round(tri * 16).astype(np.int32)
    for k in order:
        cv2.fillConvexPoly(canvas, fixed[k], rgb[k].tolist(), lineType=cv2.LINE_AA, shift=4)
    return cv2.resize(canvas, (camera.width, camera.height), interpolation=cv2.INTER_AREA)


def best_of(render, frames, passes=3):
    """Seconds a frame, the best of `passes` passes over `frames` (after one warm-up frame)."""
    render(frames[0])
    times = []
    for _ in range(passes):
        start = time.perf_counter()
        for vertices in frames:
            render(vertices)
        times.append((time.perf_counter() - start) / len(frames))
    return min(times)


def main():
    v = load_mesh_visemes()
    camera = Camera(512, 512)
    renderer = MeshRenderer(v, imagehead.shape_model(v))
    frames = [v.full(v.geometry(label)) for label in v.labels]
    shaded = best_of(renderer.render, frames)
    print(f"z-buffer, per-pixel Phong, edges 2x2 anti-aliased (MeshRenderer): {1000 * shaded:.1f} ms a frame = "
          f"{1 / shaded:.0f} frames/s at 512x512 for {len(v.faces)} triangles ({len(v.vertices)} vertices)")
    alone = best_of(lambda x: render_mesh(x, v.faces, v.colours, camera, materials=renderer.materials,
                                          parts=renderer.parts, outer=renderer.outer), frames)
    print(f"the same with render_mesh alone (all normals every frame): {1000 * alone:.1f} ms a frame = "
          f"{1 / alone:.0f} frames/s")
    flat = best_of(lambda x: painter(x, v.faces, v.colours, camera), frames, passes=1)
    print(f"the painter's rasteriser it replaced, same mesh: {1000 * flat:.1f} ms a frame = {1 / flat:.0f} frames/s "
          "(on the earlier 9600-triangle head: 22.6 ms = 44 frames/s)")
    u = imagehead.utterance_from_text("The quick brown fox jumps over the lazy dog.")
    start = time.perf_counter()
    summary = imagehead.synthesize(u, "/tmp/bench_head.glb", mesh="sample")
    print(f"GLB with the morph-weight animation: {time.perf_counter() - start:.2f} s for {summary.frames} frames")
    start = time.perf_counter()
    summary = imagehead.synthesize(u, "/tmp/bench_head.mp4", mesh="sample")
    print(f"rendered video end to end: {summary.duration / (time.perf_counter() - start):.1f}x real time")


if __name__ == "__main__":
    main()
