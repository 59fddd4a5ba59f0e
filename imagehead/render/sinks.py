"""Where frames and data go: video with sound, image sequences, track files.

Frames stream through a sink one at a time; nothing holds a whole video.
Every sink writes under a temporary name in the destination's directory and
renames at the end, so a failure or Ctrl-C leaves nothing behind.
"""

import contextlib
import csv
import io
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._io import atomic_path, write_text_atomic
from ..errors import InputError

__all__ = ["VIDEO_SUFFIXES", "FRAME_SUFFIXES", "TRACK_SUFFIXES", "output_kind", "VideoSink", "FrameSequenceSink",
           "write_track", "check_output_dir"]

VIDEO_SUFFIXES = {".mp4": ("libx264", "aac"), ".mov": ("libx264", "aac"), ".webm": ("libvpx-vp9", "libopus")}
FRAME_SUFFIXES = (".png", ".exr", ".tif", ".tiff", ".jpg")
TRACK_SUFFIXES = (".json", ".csv")
_PATTERN = re.compile(r"%0?\d*d")


def output_kind(path):
    """Return 'video', 'frames' or 'track' for an output path, from its suffix.

    A directory (existing, or a name without a suffix, which is created) or a
    name with a printf pattern (``out_%05d.png``) is an image sequence.

    Raises
    ------
    InputError
        For a suffix no sink knows.
    """
    text = str(path)
    suffix = Path(text).suffix.lower()
    if text.endswith(("/", os.sep)) or Path(text).is_dir() or not suffix:
        return "frames"
    if _PATTERN.search(Path(text).name):
        if suffix not in FRAME_SUFFIXES:
            raise InputError(f"image sequence {text!r}: the frames' suffix must be one of {', '.join(FRAME_SUFFIXES)}")
        return "frames"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    if suffix in TRACK_SUFFIXES:
        return "track"
    known = [*VIDEO_SUFFIXES, *TRACK_SUFFIXES, "a directory", "name_%05d.png", "name_%05d.exr"]
    raise InputError(f"cannot write {text!r}: no sink for {suffix or 'no suffix'}; use {', '.join(known)}")


def check_output_dir(path):
    """Raise InputError unless the output's directory exists and is writable."""
    text = str(path).rstrip("/" + os.sep) or "."
    parent = Path(text).parent
    if not parent.is_dir():
        raise InputError(f"cannot write {str(path)!r}: the directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"cannot write {str(path)!r}: the directory {str(parent)!r} is not writable")


def _to_uint8(frame):
    if frame.dtype == np.uint8:
        return frame
    return np.round(np.clip(frame, 0.0, 1.0) * 255.0).astype(np.uint8)


class VideoSink:
    """H.264 MP4/MOV or VP9 WebM through imageio-ffmpeg's bundled ffmpeg, audio muxed in.

    Use as a context manager: frames go in with :meth:`write`; leaving the
    block normally finishes the file and renames it into place, leaving by
    an exception removes it.

    Parameters
    ----------
    path : str or os.PathLike
    width, height : int
        Even numbers (yuv420p needs them).
    fps : float
    n_frames : int
        How many frames will be written; the audio is padded or cut to
        exactly n_frames / fps, so both streams last as long.
    audio : (n_samples[, n_channels]) float ndarray, optional
    sr : int, optional
    """

    def __init__(self, path, width, height, fps, n_frames, *, audio=None, sr=None):
        self.path, self.width, self.height, self.fps, self.n_frames = Path(path), width, height, fps, n_frames
        self.audio, self.sr = audio, sr
        self.written = 0
        self._stack = contextlib.ExitStack()

    def __enter__(self):
        import imageio_ffmpeg

        video_codec, audio_codec = VIDEO_SUFFIXES[self.path.suffix.lower()]
        tmp = self._stack.enter_context(atomic_path(self.path))
        audio_path = None
        if self.audio is not None:
            from ..speech.audio import write_audio

            workdir = self._stack.enter_context(tempfile.TemporaryDirectory(prefix="imagehead-"))
            n_samples = int(round(self.n_frames / self.fps * self.sr))
            audio = np.asarray(self.audio, dtype=np.float32)[:n_samples]
            pad = [(0, n_samples - audio.shape[0])] + [(0, 0)] * (audio.ndim - 1)
            audio_path = str(Path(workdir, "audio.wav"))
            write_audio(audio_path, np.pad(audio, pad), self.sr)
        if video_codec == "libx264":
            quality = ["-crf", "18", "-preset", "veryfast", "-movflags", "+faststart"]
        else:
            quality = ["-crf", "32", "-b:v", "0", "-deadline", "good", "-cpu-used", "4", "-row-mt", "1"]
        # No encoder or muxer metadata (dates, versions): the same frames give the same file.
        params = [*quality, "-map_metadata", "-1", "-fflags", "+bitexact", "-flags:v", "+bitexact",
                  "-flags:a", "+bitexact"]
        if audio_path is not None:
            params += ["-b:a", "128k"]
        self._writer = imageio_ffmpeg.write_frames(
            str(tmp), (self.width, self.height), fps=self.fps, codec=video_codec, pix_fmt_out="yuv420p",
            quality=None, macro_block_size=1, ffmpeg_log_level="error", output_params=params,
            audio_path=audio_path, audio_codec=audio_codec if audio_path else None,
        )
        self._writer.send(None)
        return self

    def write(self, frame):
        """Append one (height, width, 3) RGB frame (uint8, or float in [0, 1])."""
        frame = _to_uint8(np.asarray(frame))
        if frame.shape != (self.height, self.width, 3):
            raise InputError(f"frame has shape {frame.shape}, the video is {self.width}x{self.height} RGB")
        self._writer.send(np.ascontiguousarray(frame))
        self.written += 1

    def __exit__(self, kind, value, traceback):
        try:
            self._writer.close()  # waits for ffmpeg to finish the file, or stops it
        except BaseException as exc:
            self._stack.__exit__(type(exc), exc, exc.__traceback__)
            raise
        if kind is None and self.written != self.n_frames:
            error = InputError(f"video sink got {self.written} frames, expected {self.n_frames}")
            self._stack.__exit__(InputError, error, None)
            raise error
        return self._stack.__exit__(kind, value, traceback)


class FrameSequenceSink:
    """Numbered image files: ``name_%05d.png`` (any printf pattern) or a directory of ``frame_%05d.png``.

    PNG/TIFF/JPEG frames are 8-bit (16-bit PNG/TIFF when the viseme images
    are deeper); EXR frames are half float. The frames are written into a
    temporary directory beside the destination and moved into place at the
    end; frame k of the track is file number k.
    """

    def __init__(self, path):
        text = str(path)
        if not _PATTERN.search(Path(text).name):
            self.directory, self.pattern = Path(text.rstrip("/" + os.sep) or "."), "frame_%05d.png"
        else:
            self.directory, self.pattern = Path(text).parent, Path(text).name
        self.written = 0

    def __enter__(self):
        parent = self.directory.parent if not self.directory.exists() else self.directory
        self._tmp = Path(tempfile.mkdtemp(prefix=".imagehead-frames-", dir=parent))
        return self

    def next_path(self):
        """Return where the next file goes (in the temporary directory) and count it.

        For files another library writes (meshes); images go through :meth:`write`.
        """
        path = self._tmp / (self.pattern % self.written)
        self.written += 1
        return path

    def write(self, frame):
        """Write the next frame."""
        from ..visemes.images import write_image

        path = self.next_path()
        frame = np.asarray(frame)
        bits = 8 if frame.dtype == np.uint8 or path.suffix.lower() == ".jpg" else 16
        write_image(path, frame if frame.dtype == np.uint8 else frame.astype(np.float32), bits=bits)

    def __exit__(self, kind, value, traceback):
        try:
            if kind is None:
                self.directory.mkdir(exist_ok=True)
                for k in range(self.written):
                    name = self.pattern % k
                    os.replace(self._tmp / name, self.directory / name)
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)
        return False

    def paths(self):
        """Return the files written, in order."""
        return [self.directory / (self.pattern % k) for k in range(self.written)]


def write_track(track, path, *, landmark_names, viseme_labels):
    """Write a Track as JSON or CSV: frame, time, PCA parameters, viseme weights, landmark positions.

    Viseme weights are each viseme's share of the frame (the normalised
    dominance of eq. 5.2 for the dominance engine). Landmark positions are in
    the viseme images' pixels (origin at the top-left corner).
    """
    path = Path(path)
    geometry = track.geometry()
    weights = track.viseme_weights(viseme_labels)
    k = track.params.shape[1]
    if path.suffix.lower() == ".json":
        data = {
            "format": "imagehead-track", "version": 1, "fps": track.fps, "engine": track.engine,
            "n_components": k, "visemes": list(viseme_labels), "landmarks": list(landmark_names),
            "frames": [{"frame": i, "time": float(t), "params": track.params[i].tolist(),
                        "weights": np.round(weights[i], 6).tolist(),
                        "points": np.round(geometry[i], 4).tolist()} for i, t in enumerate(track.times)],
        }
        write_text_atomic(path, json.dumps(data, separators=(",", ":")) + "\n")
        return
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["frame", "time", *[f"b{j + 1}" for j in range(k)], *[f"w_{label}" for label in viseme_labels],
                     *[f"{name}_{axis}" for name in landmark_names for axis in "xy"]])
    for i, t in enumerate(track.times):
        writer.writerow([i, repr(float(t)), *map(repr, track.params[i].tolist()), *[f"{w:.6f}" for w in weights[i]],
                         *[f"{v:.4f}" for v in geometry[i].ravel()]])
    write_text_atomic(path, buffer.getvalue())
