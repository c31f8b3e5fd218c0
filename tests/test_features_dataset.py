"""A folder of trials → per-trial features and labels → windows."""

import numpy as np
import pytest

from gaze_autonomy.activity_objects import activity_path
from gaze_autonomy.errors import RecordingError
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.features.dataset import load_trials, trial_folders, windows
from gaze_autonomy.features.windows import gather_windows
from gaze_autonomy.recording.io import read_recording

CONFIG = FeatureConfig()


@pytest.fixture(scope="module")
def trials(tiny_corpus):
    return load_trials(tiny_corpus, "powdered_drink", CONFIG)


def test_each_labelled_step_names_its_target_through_the_step_s_order(trials):
    k = CONFIG.n_target_slots + 1
    for t in trials:
        assert t.hand_source == "labels"
        steps = np.flatnonzero(t.label >= 0)
        assert len(steps) > 0.5 * len(t)
        names = t.target_name(steps, t.label[steps] % k, CONFIG.n_target_slots)
        np.testing.assert_array_equal(names, t.label_target[steps])
        verbs = np.array(["reach", "move", "set_down", "manipulate"])[t.label[steps] // k]
        np.testing.assert_array_equal(verbs, t.label_verb[steps])
        # Unlabelled: no hand acts, a target ranked Object 4, or no whole valid window.
        rest = np.flatnonzero(t.label < 0)
        object_4 = np.isin(t.label_target[rest], t.order[rest, 3]) & (t.label_verb[rest] != "")
        assert np.all((t.label_verb[rest] == "") | ~t.valid[rest] | object_4)


def test_windows_gather_each_trial_s_rows(trials):
    ws = windows(trials, CONFIG)
    assert len(ws) == sum(int((t.label >= 0).sum()) for t in trials)
    i = len(ws) - 1
    t = trials[ws.trial_index[i]]
    own = gather_windows(t.channels, t.slots, ws.step_index[i : i + 1], CONFIG)
    np.testing.assert_array_equal(ws.x(slice(i, i + 1)), own)
    assert ws.x(np.arange(3)).shape == (3, 75, 25)
    everything = windows(trials, CONFIG, labelled_only=False)
    assert len(everything) == sum(int(t.valid.sum()) for t in trials) > len(ws)


def test_subjects_paths_and_the_cache(tiny_corpus, trials, tmp_path):
    one = load_trials(tiny_corpus, str(activity_path("powdered_drink")), CONFIG, subjects=["s02"])
    assert [t.subject for t in one] == ["s02"]
    cached = load_trials(tiny_corpus, ["powdered_drink"], CONFIG, cache_dir=tmp_path)
    again = load_trials(tiny_corpus, ["powdered_drink"], CONFIG, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == len(trials)
    for a, b, c in zip(trials, cached, again, strict=True):
        np.testing.assert_array_equal(a.channels, c.channels)
        np.testing.assert_array_equal(a.order, c.order)
        np.testing.assert_array_equal(b.label, c.label)
        assert a.fingerprint == c.fingerprint and a.objects == c.objects
    with pytest.raises(RecordingError, match="no trial of activity instant_coffee"):
        load_trials(tiny_corpus, "instant_coffee", CONFIG)


def test_the_cache_is_kept_for_the_same_data_written_on_another_machine(tiny_corpus, tmp_path):
    """The cache key (and a model card's data fingerprint) hashes what a recording says,
    numbers rounded (recording.fingerprint), not its bytes: the same corpus regenerated on
    another CPU, whose last bits differ, keeps its cache; a changed gaze sample does not."""
    import shutil

    from gaze_autonomy.recording.fingerprint import recording_fingerprint

    folder = tmp_path / "trial"
    shutil.copytree(next(f for f in trial_folders(tiny_corpus)
                         if "powdered_drink" in f.name), folder)
    first = recording_fingerprint(folder)
    gaze = folder / "gaze.csv"
    header, first_row, rest = gaze.read_text().split("\n", 2)
    cells = first_row.split(",")
    u = header.split(",").index("u")
    x = float(cells[u])

    def with_u(value):
        cells[u] = repr(value)
        gaze.write_text("\n".join([header, ",".join(cells), rest]))
        return recording_fingerprint(folder)

    assert with_u(float(np.nextafter(x, np.inf))) == first  # one ulp: another machine
    assert with_u(x + 1e-3) != first  # a millipixel: other data
    one = load_trials(folder, "powdered_drink", CONFIG, cache_dir=tmp_path / "cache")
    assert one[0].fingerprint == recording_fingerprint(folder)


def test_dominant_hand_features_empty_the_other_hand_s_block(tiny_corpus, trials):
    """hands='dominant' (the closed loop's input: the gripper is the only acting hand)."""
    dominant = FeatureConfig(hands="dominant")
    one = load_trials(tiny_corpus, "powdered_drink", dominant, subjects=[trials[0].subject])
    both = [t for t in trials if t.subject == trials[0].subject]
    hands = ("left", "right")
    for a, b in zip(one, both, strict=True):
        dom = read_recording(a.folder).meta.dominant_hand
        own, other = 1 + hands.index(dom), 2 - hands.index(dom)  # channels: GO, LHO, RHO, …
        assert not a.channels[:, :, other].any() and b.channels[:, :, other].any()
        np.testing.assert_array_equal(a.channels[:, :, own], b.channels[:, :, own])
        np.testing.assert_array_equal(a.label, b.label)
    assert FeatureConfig.from_json(dominant.to_json()) == dominant
    assert "hands" not in CONFIG.to_json()  # both hands: the keys of every earlier card
    with pytest.raises(Exception, match="hands is 'left'; expected one of both, dominant"):
        FeatureConfig(hands="left")


def test_a_gaze_cone_moves_table_and_missed_samples_onto_objects(tiny_corpus, trials):
    """gaze_cone_deg: the exact ray's object hits stay; some table hits become objects."""
    coned = FeatureConfig(gaze_cone_deg=1.5)
    one = load_trials(tiny_corpus, "powdered_drink", coned, subjects=[trials[0].subject])
    exact = [t for t in trials if t.subject == trials[0].subject]
    gained = 0
    for a, b in zip(one, exact, strict=True):
        # Each step's gaze object as a channel column (objects 0..n-1, the support n), -1: none.
        go_a, go_b = (np.where(t.channels[:, :, 0].any(axis=1), t.channels[:, :, 0].argmax(axis=1),
                               -1) for t in (a, b))
        n = len(b.objects)
        on_object = (go_b >= 0) & (go_b < n)
        np.testing.assert_array_equal(go_a[on_object], go_b[on_object])
        gained += int(((go_a >= 0) & (go_a < n) & ~on_object).sum())
    assert gained > 0
    assert coned.gaze_config().cone_half_angle_deg == 1.5
    assert FeatureConfig.from_json(coned.to_json()) == coned
    assert "gaze_cone_deg" not in CONFIG.to_json()  # the exact ray: every earlier card's keys
    for bad in (-1.0, 45.0, float("nan"), "1"):
        with pytest.raises(Exception, match="gaze_cone_deg is .*; expected a number of degrees"):
            FeatureConfig(gaze_cone_deg=bad)
