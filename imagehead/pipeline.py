"""The whole pipeline: speech in, a talking-face video (or frames, or a track) out."""

import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from threadpoolctl import threadpool_limits

from .animate import animate
from .errors import InputError
from .render import FoldWarning, FrameRenderer, FrameSequenceSink, VideoSink, check_output_dir, output_kind, write_track
from .render import output_size as resolve_size
from .speech import utterance_from_audio, utterance_from_text, utterance_from_timings
from .visemes import load_visemes

__all__ = ["Summary", "synthesize", "say", "sync", "render_timings", "AUDIO_MISMATCH_S"]

AUDIO_MISMATCH_S = 0.1
"""Largest difference (seconds) allowed between a timing file's end and its audio's."""


@dataclass(frozen=True)
class Summary:
    """What a render produced.

    Attributes
    ----------
    path : pathlib.Path
    kind : {'video', 'frames', 'track'}
    frames : int
    fps : float
    duration : float
        Seconds of output (frames / fps).
    size : (int, int) or None
        Frame width and height (None for a track file).
    engine : str
    phones : int
    seconds : float
        Wall-clock time the render took.
    folds : int
        Warps that folded (see :class:`imagehead.render.FoldWarning`).
    """

    path: Path
    kind: str
    frames: int
    fps: float
    duration: float
    size: tuple | None
    engine: str
    phones: int
    seconds: float
    folds: int = 0

    def __str__(self):
        size = f", {self.size[0]}x{self.size[1]}" if self.size else ""
        speed = f", {self.duration / self.seconds:.1f}x real time" if self.seconds > 0 else ""
        return (f"{self.path}: {self.kind}, {self.frames} frames at {self.fps:g} fps ({self.duration:.2f} s{size}), "
                f"{self.phones} phones, {self.engine}{speed}")


def synthesize(utterance, output, *, visemes=None, engine="dominance", fps=25.0, size=None, variance=0.99,
               kernel="tps", progress=None, mesh=None, **engine_options):
    """Render an Utterance on a face into `output`.

    Parameters
    ----------
    utterance : Utterance
    output : str or os.PathLike
        Its suffix picks the sink: ``.mp4``/``.mov`` (H.264 + AAC),
        ``.webm`` (VP9 + Opus), a directory or ``name_%05d.png``/``.exr``
        (frames), ``.json``/``.csv`` (the track).
    visemes : VisemeSet or path, optional
        Default: the bundled sample face.
    engine : {'dominance', 'interpolate'}
    fps : float
    size : None, int, str or (int, int)
        Output size, aspect kept: width, or 'WxH' as a bounding box.
    variance : float
        Share of shape variance the PCA model keeps.
    kernel : str
        RBF kernel of the warps.
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame.
    mesh : str or os.PathLike, optional
        3D mode: a GLB head with one morph target per viseme ('sample' for
        the bundled head); see :func:`imagehead.mesh.synthesize_mesh` for
        the outputs it adds (``.glb``, ``name_%05d.obj``).
    **engine_options
        Constrained engine: ``articulation``, ``gamma``, ``relax``,
        ``constraints`` (see :func:`imagehead.trajectory.synthesize_track`).

    Returns
    -------
    Summary

    Raises
    ------
    InputError
        For an output no sink knows, a missing or unwritable directory, a
        bad size or fps, and anything the stages reject.
    """
    if mesh is not None:
        from .mesh import synthesize_mesh

        return synthesize_mesh(utterance, output, mesh=mesh, engine=engine, fps=fps, size=size, variance=variance,
                               progress=progress, **engine_options)
    started = time.perf_counter()
    kind = output_kind(output)
    check_output_dir(output)
    if visemes is None or not hasattr(visemes, "points"):
        visemes = load_visemes(visemes)
    width, height = resolve_size(size, visemes.width, visemes.height, even=kind == "video")
    track = animate(utterance, visemes, engine=engine, fps=fps, variance=variance, **engine_options)
    n = len(track)
    if kind == "track":
        write_track(track, output, landmark_names=visemes.names, viseme_labels=visemes.labels)
        return Summary(Path(output), kind, n, track.fps, n / track.fps, None, engine, len(utterance),
                       time.perf_counter() - started)
    renderer = FrameRenderer(visemes, track.model, size=(width, height), kernel=kernel)
    if kind == "video":
        sink = VideoSink(output, width, height, track.fps, n, audio=utterance.audio, sr=utterance.sr)
    else:
        sink = FrameSequenceSink(output)
    # The warps' small matrix products gain nothing from BLAS threads, whose
    # spinning steals the cores OpenCV's remap runs on (measured: 10.8 ms a
    # frame at 512x512 with them, 6.6 ms without).
    with threadpool_limits(1, user_api="blas"), warnings.catch_warnings():
        warnings.simplefilter("ignore", FoldWarning)  # summarised below, once
        with sink:
            for index, frame in enumerate(renderer.frames(track)):
                sink.write(frame)
                if progress is not None:
                    progress(index + 1, n)
    warning = renderer.fold_warning()
    if warning is not None:
        warnings.warn(warning, stacklevel=2)
    return Summary(Path(output), kind, n, track.fps, n / track.fps, (width, height), engine, len(utterance),
                   time.perf_counter() - started, folds=len(renderer.folds))


def _check_output(output, options):
    if options.get("mesh") is not None:
        from .mesh.pipeline import _kind

        _kind(output)
    else:
        output_kind(output)


def say(text, output, *, tts="espeak", voice=None, rate=175, **options):
    """Speak `text` and render it: text -> TTS -> video. Options as for :func:`synthesize`."""
    _check_output(output, options)  # reject a bad output before synthesizing speech
    return synthesize(utterance_from_text(text, tts=tts, voice=voice, rate=rate), output, **options)


def sync(audio, text, output, **options):
    """Align recorded speech to its transcript and render it. Options as for :func:`synthesize`."""
    _check_output(output, options)
    return synthesize(utterance_from_audio(audio, text), output, **options)


def render_timings(timings, output, *, audio=None, tier=None, alphabet="arpabet", **options):
    """Render a phone-timing file, with the recording it times when given.

    Raises
    ------
    InputError
        Also when the timings and the audio differ in length by more than
        :data:`AUDIO_MISMATCH_S`.
    """
    _check_output(output, options)
    utterance = utterance_from_timings(timings, audio=audio, tier=tier, alphabet=alphabet)
    if audio is not None:
        audio_end = utterance.audio.shape[0] / utterance.sr
        if abs(audio_end - utterance.bounds[-1]) > AUDIO_MISMATCH_S:
            raise InputError(
                f"the timings in {str(timings)!r} end at {utterance.bounds[-1]:.3f} s but the audio "
                f"{str(audio)!r} lasts {audio_end:.3f} s; they differ by more than {AUDIO_MISMATCH_S * 1000:.0f} ms "
                "(wrong file?)")
    return synthesize(utterance, output, **options)

