"""What a render produced: one record every renderer and sink reports through."""

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Summary"]


@dataclass(frozen=True)
class Summary:
    """What a render produced.

    Attributes
    ----------
    path : pathlib.Path
    kind : str
        The sink's kind: 'video', 'frames', 'track', 'cues', 'glb', 'meshes'.
    frames : int
    fps : float
    duration : float
        Seconds of output (frames / fps).
    size : (int, int) or None
        Frame width and height (None for data outputs).
    engine : str
    phones : int
    seconds : float
        Wall-clock time the render took.
    folds : int
        Warps that folded (see :class:`imagehead.render.FoldWarning`).
    notes : tuple of str
        Things the user should know (a relaxed acceleration bound, ...).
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
    notes: tuple = field(default_factory=tuple)

    def __str__(self):
        size = f", {self.size[0]}x{self.size[1]}" if self.size else ""
        speed = f", {self.duration / self.seconds:.1f}x real time" if self.seconds > 0 else ""
        return (f"{self.path}: {self.kind}, {self.frames} frames at {self.fps:g} fps ({self.duration:.2f} s{size}), "
                f"{self.phones} phones, {self.engine}{speed}")
