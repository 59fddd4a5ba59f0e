import shutil
from pathlib import Path

import pytest

import imagehead

GRID = Path(__file__).resolve().parents[2] / "shared" / "data" / "grid"
DATA = Path(__file__).resolve().parent / "data"

SENTENCE = "the time is now quarter to ten"


@pytest.fixture(scope="session")
def spoken():
    """espeak-ng's Utterance (with audio) for the issue's sentence."""
    return imagehead.utterance_from_text(SENTENCE)


@pytest.fixture(scope="session")
def grid_dir():
    if not GRID.is_dir():
        pytest.skip(f"the GRID clips are not at {GRID}")
    return GRID


needs_festival = pytest.mark.skipif(shutil.which("festival") is None,
                                    reason="the festival program is not installed (apt-get install festival)")
