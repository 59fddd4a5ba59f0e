"""imagehead: talking faces from viseme images and speech.

The speech front end is available now (:mod:`imagehead.speech`); the later
stages (viseme sets, trajectories, rendering) build on the :class:`Utterance`
it returns.
"""

from .errors import ImageheadError, InputError, MissingDependencyError
from .speech import (
    Utterance,
    read_timings,
    utterance_from_audio,
    utterance_from_text,
    utterance_from_timings,
    write_timings,
)

__version__ = "0.1.0"

__all__ = [
    "ImageheadError", "InputError", "MissingDependencyError", "Utterance",
    "utterance_from_text", "utterance_from_audio", "utterance_from_timings",
    "read_timings", "write_timings", "__version__",
]
