"""Writing output files so that a failure never leaves half a file behind."""

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; move it onto `path` on success.

    The temporary file lives in the destination's directory so the final
    ``os.replace`` is an atomic rename on the same file system. If the body
    raises, the temporary file is removed and `path` is left untouched.

    Parameters
    ----------
    path : str or os.PathLike
        The final destination.

    Yields
    ------
    tmp : pathlib.Path
        Where to write. Its suffix equals the destination's, so writers that
        choose a format by suffix (soundfile, ffmpeg) behave the same.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".part{path.suffix}", dir=directory
    )
    os.close(fd)
    tmp = Path(tmp)
    # mkstemp makes the file private (0600); outputs get the usual permissions.
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path, text):
    """Write `text` (UTF-8) to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")
