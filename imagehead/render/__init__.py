"""Rendering: frames from a Track, and the sinks they stream into."""

from .frames import FoldWarning, FrameRenderer, output_size
from .sinks import (
    FRAME_SUFFIXES,
    TRACK_SUFFIXES,
    VIDEO_SUFFIXES,
    FrameSequenceSink,
    VideoSink,
    check_output_dir,
    output_kind,
    write_track,
)

__all__ = ["FRAME_SUFFIXES", "TRACK_SUFFIXES", "VIDEO_SUFFIXES", "FoldWarning", "FrameRenderer",
           "FrameSequenceSink", "VideoSink", "check_output_dir", "output_kind", "output_size", "write_track"]
