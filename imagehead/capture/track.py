"""Landmarks tracked through a video: detection, rigid-motion removal, smoothing (thesis 4.1-4.3)."""

import numpy as np

from .detector import N_MESH_POINTS, NAMES, FaceTracker, mesh_to_points
from .kalman import smooth_points
from .record import Capture
from .rigid import stabilise
from .video import VideoReader

__all__ = ["track_video"]


def track_video(path, *, raw=False, progress=None, face_mesh=False):
    """Track the landmarks of the face in a video.

    Every frame goes through the face-landmark detector
    (:class:`~imagehead.capture.detector.FaceTracker`, MediaPipe Face Mesh
    following the face from frame to frame). Then, unless `raw`, the rigid
    head motion is removed (a robust similarity fit on the stable points,
    :func:`~imagehead.capture.rigid.stabilise`, thesis 4.3.2) and the
    detector's noise with it by a Kalman filter and RTS smoother
    (:func:`~imagehead.capture.kalman.smooth_points`, 4.3).

    Parameters
    ----------
    path : str or os.PathLike
        Any video ffmpeg reads.
    raw : bool
        Keep the detector's own coordinates (no stabilising, no smoothing).
        The head pose is estimated either way.
    progress : callable, optional
        ``progress(done, total)`` after each frame; `total` is the frame
        count the container announces (an estimate), reached only at the end.
    face_mesh : bool
        Keep the detector's whole 3D mesh of every frame as well
        (:attr:`Capture.face_mesh <imagehead.capture.Capture>`, as detected:
        3D stabilising is :mod:`imagehead.capture.mesh3d`'s), for a 3D head
        of the person. 478 points a frame in float32: 5.7 kB a frame, 8.6 MB
        a minute at 25 fps.

    Returns
    -------
    capture : Capture
        Every non-anchor landmark of the template, per frame, in the video's
        pixels (stabilised: in the coordinates of the take's median head
        position); NaN, points and pose, where no face was found. Frame `k`
        is at ``k / fps`` seconds.

    Raises
    ------
    InputError
        If the video is missing or unreadable.
    MissingDependencyError
        Without the ``imagehead[capture]`` extra (MediaPipe).
    """
    detected, meshes = [], []
    with VideoReader(path) as video:
        total = video.n_frames
        with FaceTracker() as tracker:
            for frame in video:
                mesh = tracker.mesh(frame)
                detected.append(np.full((len(NAMES), 2), np.nan) if mesh is None else mesh_to_points(mesh))
                if face_mesh:
                    meshes.append(np.full((N_MESH_POINTS, 3), np.nan, np.float32) if mesh is None
                                  else mesh.astype(np.float32))
                if progress is not None:
                    progress(min(len(detected), total - 1), total)
        fps, size = video.fps, video.size
    if progress is not None:
        progress(total, total)
    n = len(detected)
    points = np.stack(detected) if detected else np.zeros((0, len(NAMES), 2))
    times = np.arange(n) / fps
    found = np.isfinite(points).all(axis=(1, 2)) if n else np.zeros(0, dtype=bool)
    mesh = (np.stack(meshes) if meshes else np.zeros((0, N_MESH_POINTS, 3), np.float32)) if face_mesh else None
    if not found.any():
        return Capture(times, points, NAMES, np.full((n, 4), np.nan), fps, size, source=str(path), face_mesh=mesh)
    stable, pose = stabilise(points, NAMES)
    if not raw:
        points = smooth_points(stable, fps)
        points[~found] = np.nan  # the smoother bridges gaps; where no face was seen, none is reported
    return Capture(times, points, NAMES, pose, fps, size, source=str(path), face_mesh=mesh)
