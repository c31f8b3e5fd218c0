"""Shared fixtures: the real recordings in ../shared/data (skipped where absent); the fixed
hypothesis profile; the bad-input battery's counts in the test summary."""

import os
from pathlib import Path

import pytest
from bad_input import COUNTS
from hypothesis import settings

# Every run repeats exactly (CI included): derandomized examples, no deadline (a busy 2-core
# machine misses any fixed one), no example database between runs. HYPOTHESIS_PROFILE=explore
# draws fresh random examples, more of them, for hunting locally.
settings.register_profile("ci", derandomize=True, deadline=None, database=None,
                          print_blob=True)
settings.register_profile("explore", max_examples=200, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

REPO = Path(__file__).resolve().parents[1]
# A checkout's ../shared/data; GAZE_AUTONOMY_SHARED_DATA points a git worktree elsewhere.
SHARED_DATA = Path(os.environ.get("GAZE_AUTONOMY_SHARED_DATA") or REPO.parent / "shared" / "data")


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


def pytest_terminal_summary(terminalreporter):
    """The bad-input battery's inputs tried, per reader and per command, and how each ended
    (a refusal: exit 2 and one line naming the file; for a reader no command reads yet, its
    one-line error)."""
    if not COUNTS:
        return
    tr = terminalreporter
    tr.section("bad-input battery: inputs tried")
    for kind in ("reader", "command"):
        names = sorted({n for k, n, _ in COUNTS if k == kind})
        for name in names:
            refused, accepted = COUNTS[(kind, name, "refused")], COUNTS[(kind, name, "accepted")]
            tr.write_line(f"{kind:8} {name:36} {refused + accepted:4} tried: {refused:4} refused"
                          f" in one line, {accepted:4} valid and accepted")
    total = sum(COUNTS.values())
    tr.write_line(f"{'':8} {'all':36} {total:4} tried; none ended in a traceback")
