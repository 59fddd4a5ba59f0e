"""Capture: a person's talking head from a video of them (thesis chapter 4).

- :mod:`.record`: the :class:`Capture` record, tracked landmarks per frame.
- :mod:`.kalman`: sensor-noise removal, a Kalman filter with a fixed-interval
  (Rauch-Tung-Striebel) smoother, noise levels estimated from the data (4.3).
- :mod:`.rigid`: rigid head motion, estimated by a robust similarity fit on
  the stable points and removed (4.3.2).
- :mod:`.detector`, :mod:`.video`, :mod:`.track`: MediaPipe Face Mesh on every
  frame of a video, mapped onto the template's landmark names (the
  ``imagehead[capture]`` extra).
- :mod:`.build`: ``imagehead capture``, a person's own viseme set (4.2, 5.2.1).
- :mod:`.mesh3d`: the same person's 3D head, their captured 3D viseme shapes
  as morph targets of their Face Mesh (6.3), which capture writes as ``face.glb``.
- :mod:`.retarget`: captured motion driving another face (4.4.2).
"""

from .kalman import estimate_noise, rts_smooth, smooth_points
from .record import POSE_COLUMNS, STABLE_POINTS, Capture, read_capture, write_capture
from .rigid import apply_similarity, fit_similarity, stabilise
from .track import track_video
from .video import VideoReader, read_video_frames

__all__ = ["Capture", "POSE_COLUMNS", "STABLE_POINTS", "read_capture", "write_capture", "estimate_noise",
           "rts_smooth", "smooth_points", "fit_similarity", "apply_similarity", "stabilise", "track_video",
           "VideoReader", "read_video_frames"]
