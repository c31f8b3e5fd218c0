"""Shared fixtures: the real recordings in ../shared/data (skipped where absent)."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real eye-tracker and motion-capture recordings, or skip."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not found at {SHARED_DATA} (a user checkout has none)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory) -> Path:
    """A generated corpus of two subjects, one powdered-drink trial each (~30 s per trial)."""
    from gaze_autonomy.human.generator import generate_corpus

    out = tmp_path_factory.mktemp("tiny_corpus")
    generate_corpus(
        out, subjects=2, trials=1, activities="powdered_drink", truth=False, processes=1,
        progress=False,
    )
    return out
