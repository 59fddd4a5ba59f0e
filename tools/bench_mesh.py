"""Benchmark of the 3D mode's renderer and exports (run on demand).

    python tools/bench_mesh.py

Frames per second of rendering the sample head at 512x512 with the painter's
rasteriser, against a per-pixel NumPy z-buffer of the same mesh (the
alternative a pure-Python project would write), and the GLB export time.
"""

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imagehead  # noqa: E402
from imagehead.mesh import Camera, load_mesh_visemes, render_mesh  # noqa: E402


def zbuffer(vertices, faces, colours, camera):
    """A straightforward vectorised z-buffer: per triangle, barycentric tests over its bounding box."""
    xy, depth = camera.project(vertices)
    image = np.zeros((camera.height, camera.width, 3))
    z = np.full((camera.height, camera.width), np.inf)
    for face in faces:
        p = xy[face]
        x0, y0 = np.floor(p.min(axis=0)).astype(int)
        x1, y1 = np.ceil(p.max(axis=0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, camera.width - 1), min(y1, camera.height - 1)
        if x1 < x0 or y1 < y0:
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
        (ax, ay), (bx, by), (cx, cy) = p
        det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
        if abs(det) < 1e-12:
            continue
        w0 = ((by - cy) * (gx - cx) + (cx - bx) * (gy - cy)) / det
        w1 = ((cy - ay) * (gx - cx) + (ax - cx) * (gy - cy)) / det
        w2 = 1 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        d = w0 * depth[face[0]] + w1 * depth[face[1]] + w2 * depth[face[2]]
        region = z[y0:y1 + 1, x0:x1 + 1]
        closer = inside & (d < region)
        region[closer] = d[closer]
        image[y0:y1 + 1, x0:x1 + 1][closer] = colours[face].mean(axis=0)
    return image


def main():
    v = load_mesh_visemes()
    colours = v.colours
    camera = Camera(512, 512)
    frames = [v.full(v.geometry(label)) for label in v.labels]
    render_mesh(frames[0], v.faces, colours, camera)
    start = time.perf_counter()
    for vertices in frames * 3:
        render_mesh(vertices, v.faces, colours, camera)
    painter = (time.perf_counter() - start) / (3 * len(frames))
    print(f"painter's rasteriser (OpenCV fills, 2x supersampled): {1000 * painter:.1f} ms a frame = "
          f"{1 / painter:.0f} frames/s at 512x512 for {len(v.faces)} triangles")
    start = time.perf_counter()
    zbuffer(frames[-1], v.faces, colours, camera)
    print(f"per-triangle NumPy z-buffer, same mesh: {time.perf_counter() - start:.2f} s a frame")
    u = imagehead.utterance_from_text("The quick brown fox jumps over the lazy dog.")
    start = time.perf_counter()
    summary = imagehead.synthesize(u, "/tmp/bench_head.glb", mesh="sample")
    print(f"GLB with the morph-weight animation: {time.perf_counter() - start:.2f} s for {summary.frames} frames")
    start = time.perf_counter()
    summary = imagehead.synthesize(u, "/tmp/bench_head.mp4", mesh="sample")
    print(f"rendered video end to end: {summary.duration / (time.perf_counter() - start):.1f}x real time")


if __name__ == "__main__":
    main()
