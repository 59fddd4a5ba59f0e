"""Trajectory synthesis: viseme targets to shape parameters over time."""

from .engines import (
           ENGINE_NAMES,
           ENGINES,
           dominance,
           dominance_weights,
           interpolate,
           interpolate_weights,
           sine_transition,
)
from .targets import Targets, default_dominance, default_range, make_targets
from .track import Track, frame_times, synthesize_track

__all__ = ["ENGINE_NAMES", "ENGINES", "Targets", "Track", "default_dominance", "default_range", "dominance",
           "dominance_weights", "frame_times", "interpolate", "interpolate_weights", "make_targets", "sine_transition",
           "synthesize_track"]
