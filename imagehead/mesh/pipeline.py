"""3D mesh mode: the same trajectory engines driving a head's morph targets (thesis 6.1, 6.3)."""

import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from ..animate import animate, shape_model
from ..errors import InputError
from .gltf import write_glb
from .meshset import load_mesh_visemes
from .raster import Camera, render_mesh

__all__ = ["synthesize_mesh", "MESH_SUFFIXES"]

MESH_SUFFIXES = (".obj", ".ply")


def _kind(output):
    from ..render import output_kind

    text = str(output)
    suffix = Path(text).suffix.lower()
    if suffix == ".glb":
        return "glb"
    if suffix in MESH_SUFFIXES and "%" in Path(text).name:
        return "meshes"
    return output_kind(output)


def synthesize_mesh(utterance, output, *, mesh=None, engine="dominance", fps=25.0, size=None, variance=0.99,
                    progress=None, **engine_options):
    """Animate a head mesh for an Utterance and write `output`.

    Parameters
    ----------
    utterance : Utterance
    output : str or os.PathLike
        ``.glb``: the mesh with one morph target per shape component and an
        animation of their weights (the track itself), the audio written
        beside as ``.wav``; ``name_%05d.obj`` / ``.ply``: one mesh per frame;
        ``.mp4``/``.mov``/``.webm``: a rendered video with the audio;
        ``name_%05d.png`` or a directory: rendered frames; ``.json``/``.csv``:
        the track.
    mesh : str or os.PathLike, optional
        A GLB with one morph target per viseme (default: the sample head).
    engine, fps, variance, progress, **engine_options
        As for :func:`imagehead.synthesize`.
    size : int, str or (int, int), optional
        Rendered output size (default 512x512).

    Returns
    -------
    Summary
    """
    from ..pipeline import Summary
    from ..render import FrameSequenceSink, VideoSink, check_output_dir, write_track
    from ..render import output_size as resolve_size

    started = time.perf_counter()
    kind = _kind(output)
    check_output_dir(output)
    visemes = load_mesh_visemes(mesh)
    model = shape_model(visemes, variance=variance)
    track = animate(utterance, visemes, engine=engine, fps=fps, model=model, **engine_options)
    n = len(track)
    done = lambda size_=None: Summary(Path(output), kind, n, track.fps, n / track.fps, size_, engine,  # noqa: E731
                                      len(utterance), time.perf_counter() - started)
    if kind == "track":
        write_track(track, output, landmark_names=[f"v{i}" for i in visemes.moving], viseme_labels=visemes.labels)
        return done()
    if kind == "glb":
        base = visemes.full(model.mean)
        components = np.zeros((model.n_components, *visemes.vertices.shape))
        components[:, visemes.moving] = model.components.reshape(model.n_components, -1, 3)
        write_glb(output, base, visemes.faces, colours=visemes.colours, targets=components,
                  target_names=[f"pc{j + 1}" for j in range(model.n_components)],
                  animation=(track.times, track.params))
        if utterance.audio is not None:
            from ..speech import write_audio

            write_audio(Path(output).with_suffix(".wav"), utterance.audio, utterance.sr)
        return done()
    frames = visemes.full(track.geometry())
    if kind == "meshes":
        import trimesh

        sink = FrameSequenceSink(output)
        with sink:
            for index, vertices in enumerate(frames):
                trimesh.Trimesh(vertices, visemes.faces, process=False).export(sink.next_path())
                if progress is not None:
                    progress(index + 1, n)
        return done()
    width, height = resolve_size(size, 512, 512, even=kind == "video")
    camera = Camera(width, height)
    colours = visemes.colours if visemes.colours is not None else np.full((len(visemes.vertices), 3), 0.8)
    if kind == "video":
        sink = VideoSink(output, width, height, track.fps, n, audio=utterance.audio, sr=utterance.sr)
    elif kind == "frames":
        sink = FrameSequenceSink(output)
    else:
        raise InputError(f"cannot write {str(output)!r} in mesh mode")
    with threadpool_limits(1, user_api="blas"), sink:
        for index, vertices in enumerate(frames):
            sink.write(render_mesh(vertices, visemes.faces, colours, camera))
            if progress is not None:
                progress(index + 1, n)
    return done((width, height))
