"""Writing output files so that a failure never leaves half a file behind.

Temporary names carry the writing process's id, so a later run can tell the
leftovers of a killed run (whose process is gone) from another run's work in
progress, and remove them (:func:`remove_stale_temporaries`).
"""

import contextlib
import os
import re
import shutil
import tempfile
from pathlib import Path

__all__ = ["atomic_path", "write_text_atomic", "temporary_directory", "remove_stale_temporaries", "TEMP_PREFIX"]

TEMP_PREFIX = ".imagehead-"
"""Every temporary file or folder imagehead makes starts with this, then the process id."""
_STALE = re.compile(re.escape(TEMP_PREFIX) + r"(\d+)-")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; move it onto `path` on success.

    The temporary file lives in the destination's directory so the final
    ``os.replace`` is an atomic rename on the same file system. If the body
    raises (including KeyboardInterrupt and the SIGTERM the command line
    turns into an exception), the temporary file is removed and `path` is
    left untouched.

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
    remove_stale_temporaries(directory)
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-", suffix=f".part{path.suffix}", dir=directory)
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


@contextlib.contextmanager
def temporary_directory(parent=None):
    """Yield a new directory (in `parent`, default the system's temporary folder), removed at the end."""
    if parent is not None:
        remove_stale_temporaries(parent)
    path = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-", dir=parent))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def remove_stale_temporaries(directory):
    """Remove imagehead's temporaries in `directory` whose writing process no longer runs.

    Returns the paths removed. A killed run (SIGKILL, a power cut) cannot
    clean up after itself; the next run in the same place does.
    """
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory or "."):
            match = _STALE.match(entry.name)
            if match is None or _alive(int(match.group(1))):
                continue
            with contextlib.suppress(OSError):
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path)
                else:
                    os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path, text):
    """Write `text` (UTF-8) to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")
