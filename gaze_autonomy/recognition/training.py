"""Training the recogniser on windows, and its checkpoint (safetensors weights + a JSON card).

The paper's recipe: Adam, batch 128, 20 epochs, dropout 0.3, cross-entropy weighted by class
(each seen class weighted by N / (n_seen · n_class), so every class counts alike), pair
classes never seen in training excluded (masked out of the softmax). The input normalisation
(per-feature mean and standard deviation) is fitted on the training windows only.

Speed: one torch thread per process (two processes on two cores beat one process with two
threads for this small network); oneDNN's LSTM kernels, torch's default on CPU: PyTorch's own
run each of the 75 steps as a dozen small autograd ops and train 1.3–1.5× slower (batch 128,
one thread, torch 2.13, the 2-core benchmark machine, interleaved runs, thread CPU time);
oneDNN pays ~0.1 s in a process's first epoch for its primitives, and its weights differ from
the other kernels' by ~1e-7 after an epoch; batches gathered from the per-step arrays with one
flat numpy take each (no per-window Python); a single pre-shuffled permutation per epoch.

A run folder holds ``model.safetensors`` (parameters only: nothing executes on load),
``card.json`` (feature config, classes, normalisation, class mask, training config, data
fingerprint, metrics, loss history, package version, the command, the weights' sha256) and
``loss.png``. :func:`load_run` checks the card's format and keys, the weights' hash and
shapes, and — when asked — the feature config and activities, and says what differs.

Calibration: the class weights make the network's softmax a class-balanced posterior (every
class as if equally frequent), which is what the paper's per-class F1 asks for, but not a
probability a trigger threshold can rest on: a window the training data would call 3:1 for
"reach Object 1" over "reach Object 2" comes out near 50 / 50 when Object 2 is the rarer
class. The card keeps the training windows' class frequencies (``class_prior``) and
``predict_proba(..., calibrated=True)`` multiplies them back in (:func:`calibrate`); the
closed loop's recogniser uses it (docs/studies/loop_trigger).
"""

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from gaze_autonomy import __version__
from gaze_autonomy.errors import ConfigError, RecognitionError, allowed
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.features.dataset import WindowSet
from gaze_autonomy.io_atomic import atomic_directory, write_text_atomic
from gaze_autonomy.recognition.inference import marginals

CARD_FORMAT = "gaze-autonomy/recogniser@1"
CARD_FILE = "card.json"
WEIGHTS_FILE = "model.safetensors"
LOSS_PLOT_FILE = "loss.png"
NORM_SAMPLE_WINDOWS = 20000
PREDICT_BATCH = 2048
# A card's network sizes are checked before the network is built: a larger one is refused
# rather than allocated (the paper's is LSTM 64, dense 30 × 3).
MAX_LAYER_SIZE = 4096


@dataclass(frozen=True)
class TrainConfig:
    """How to train (defaults: the paper's recipe)."""

    epochs: int = 20
    batch_size: int = 128
    lr: float = 1e-3  # Keras' Adam default, which the paper used
    seed: int = 0
    dropout: float = 0.3
    lstm_hidden: int = 64
    dense: int = 30
    n_dense: int = 3
    threads: int = 1
    # Train on every k-th labelled window only (1: all, the paper's protocol). Windows of
    # neighbouring steps differ by one row of w; k > 1 trades a little data for k× speed.
    window_stride: int = 1

    def validate(self) -> None:
        for key in ("epochs", "batch_size", "lstm_hidden", "dense", "n_dense", "threads",
                    "window_stride"):
            value = getattr(self, key)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"train config {key} is {value!r}; expected an integer >= 1")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ConfigError(f"train config seed is {self.seed!r}; expected an integer")
        for key, ok, what in (("lr", lambda v: v > 0, "> 0"),
                              ("dropout", lambda v: 0 <= v < 1, "in [0, 1)")):
            value = getattr(self, key)
            if not isinstance(value, int | float) or isinstance(value, bool) or not ok(value):
                raise ConfigError(f"train config {key} is {value!r}; expected a number {what}")


@dataclass
class TrainedRecogniser:
    """A trained network with everything needed to use it and to say where it came from."""

    model: object  # recognition.model.Recogniser
    feature_config: FeatureConfig
    train_config: TrainConfig
    activities: tuple[str, ...] = ()
    data_fingerprint: str = ""
    n_windows: int = 0
    history: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    # (C,) the training windows' class frequencies (module docstring, "Calibration"); None
    # for a card written before they were kept (``gaze-autonomy calibrate`` adds them).
    class_prior: np.ndarray | None = None

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.feature_config.class_names

    def predict_proba(self, X: np.ndarray, batch: int = PREDICT_BATCH,
                      calibrated: bool = False) -> np.ndarray:
        """(N, C) float32 pair probabilities of raw windows X (N, w, F); ``calibrated``: the
        network's class-balanced output turned into the training frequencies' posterior
        (:func:`calibrate`)."""
        import torch

        prior = self.require_prior() if calibrated else None
        X = np.asarray(X, dtype=np.float32)
        _check_windows(X, self.feature_config)
        if self.model.training:  # eval() walks every submodule: not on each online step
            self.model.eval()
        out = []
        with torch.inference_mode():
            for s in range(0, len(X), batch):
                x = torch.from_numpy(np.ascontiguousarray(X[s : s + batch]))
                out.append(self.model.probabilities(x).numpy())
        n_classes = len(self.class_names)
        probs = np.concatenate(out) if out else np.zeros((0, n_classes), np.float32)
        return calibrate(probs, prior) if calibrated else probs

    def require_prior(self) -> np.ndarray:
        """The class prior, or a RecognitionError saying how to add it."""
        if self.class_prior is None:
            raise RecognitionError(
                "the recogniser's card has no class_prior (trained before it was kept), so its "
                "output cannot be calibrated; add it with `gaze-autonomy calibrate --model RUN "
                "--data DIR` (the data it was trained on) or retrain")
        return self.class_prior

    def predict_windows(self, windows: WindowSet, batch: int = PREDICT_BATCH) -> np.ndarray:
        """(N, C) pair probabilities of a WindowSet, gathered batch by batch."""
        _check_same_config(windows.config, self.feature_config, "the windows")
        parts = [
            self.predict_proba(windows.x(slice(s, s + batch)), batch)
            for s in range(0, len(windows), batch)
        ]
        return np.concatenate(parts) if parts else np.zeros((0, len(self.class_names)), np.float32)


def _check_windows(X: np.ndarray, config: FeatureConfig) -> None:
    if X.ndim != 3 or X.shape[1:] != (config.window_steps, config.n_features):
        raise RecognitionError(
            f"windows have shape {X.shape}; this model takes (N, {config.window_steps}, "
            f"{config.n_features}) (features {','.join(config.features)})"
        )


def _check_same_config(got: FeatureConfig, want: FeatureConfig, what: str) -> None:
    if got != want:
        w = want.to_json()
        diff = {k: (v, w[k]) for k, v in got.to_json().items() if w[k] != v}
        raise RecognitionError(
            f"{what} were made with another feature config than the model's: "
            + "; ".join(f"{k} {a} vs the model's {b}" for k, (a, b) in diff.items())
        )


def class_prior(y: np.ndarray, n_classes: int) -> np.ndarray:
    """(C,) the classes' frequencies among the labels ``y`` (the training windows')."""
    counts = np.bincount(np.asarray(y, dtype=np.int64), minlength=n_classes).astype(float)
    return counts / max(counts.sum(), 1.0)


def calibrate(probs: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """Class-balanced probabilities (N, C) → the posterior under the training frequencies.

    Trained with weights w_c ∝ 1 / n_c, the network's optimum is q(c|x) ∝ p(c|x) / π_c, so
    p(c|x) ∝ q(c|x) · π_c (the prior adjustment of Saerens, Latinne & Decaestecker 2002).
    NaN rows (invalid input) stay NaN."""
    p = np.asarray(probs, dtype=np.float64) * np.asarray(prior, dtype=np.float64)
    total = p.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(total > 0, p / total, np.nan)
    return out.astype(np.float32)


def training_labels(windows: WindowSet, train_config: TrainConfig) -> WindowSet:
    """The windows ``train`` fits: the labelled ones, every ``window_stride``-th."""
    labelled = windows.subset(windows.y >= 0)
    if train_config.window_stride > 1:
        labelled = labelled.subset(np.arange(len(labelled)) % train_config.window_stride == 0)
    return labelled


def class_weights(y: np.ndarray, n_classes: int) -> np.ndarray:
    """(C,) weights N / (n_seen · n_c) of the seen classes, 0 for unseen ones."""
    counts = np.bincount(y, minlength=n_classes).astype(float)
    seen = counts > 0
    return np.where(seen, len(y) / (seen.sum() * np.maximum(counts, 1)), 0.0)


def fit_normalisation(windows: WindowSet, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and std (F,) over (a seeded sample of) the training windows' rows."""
    rng = np.random.default_rng(seed)
    n = len(windows)
    pick = np.sort(rng.choice(n, size=min(n, NORM_SAMPLE_WINDOWS), replace=False))
    rows = windows.x(pick).reshape(-1, windows.n_features).astype(np.float64)
    mean = rows.mean(axis=0)
    std = rows.std(axis=0)
    return mean.astype(np.float32), np.where(std > 1e-6, std, 1.0).astype(np.float32)


def train(
    windows: WindowSet,
    feature_config: FeatureConfig,
    train_config: TrainConfig = TrainConfig(),
    progress: bool = True,
    activities: tuple[str, ...] = (),
) -> TrainedRecogniser:
    """Trains a recogniser on the labelled windows (y >= 0) of ``windows``."""
    import torch
    from tqdm import tqdm

    from gaze_autonomy.recognition.model import Recogniser, RecogniserConfig, set_seed

    train_config.validate()
    _check_same_config(windows.config, feature_config, "the windows")
    labelled = training_labels(windows, train_config)
    if len(labelled) == 0:
        raise RecognitionError("no labelled windows to train on")
    torch.set_num_threads(train_config.threads)
    set_seed(train_config.seed)
    n_classes = len(feature_config.class_names)
    model = Recogniser(
        RecogniserConfig(
            n_features=feature_config.n_features,
            n_classes=n_classes,
            lstm_hidden=train_config.lstm_hidden,
            dense=train_config.dense,
            n_dense=train_config.n_dense,
            dropout=train_config.dropout,
        )
    )
    mean, std = fit_normalisation(labelled, train_config.seed)
    weight = class_weights(labelled.y, n_classes)
    model.feature_mean.copy_(torch.from_numpy(mean))
    model.feature_std.copy_(torch.from_numpy(std))
    model.class_mask.copy_(torch.from_numpy(weight > 0))
    weight_t = torch.from_numpy(weight.astype(np.float32))
    y_all = torch.from_numpy(labelled.y.astype(np.int64))
    opt = torch.optim.Adam(model.parameters(), lr=train_config.lr)
    rng = np.random.default_rng(train_config.seed)
    n, bs = len(labelled), train_config.batch_size
    history = {"loss": [], "accuracy": [], "epoch_s": []}
    bar = tqdm(total=train_config.epochs * n, desc="train", unit="win", unit_scale=True,
               disable=not progress)
    start, start_cpu = time.perf_counter(), time.thread_time()
    for epoch in range(train_config.epochs):
        model.train()
        t0 = time.perf_counter()
        perm = rng.permutation(n)
        total_loss, correct = 0.0, 0
        for s in range(0, n, bs):
            idx = perm[s : s + bs]
            xb = torch.from_numpy(labelled.x(idx))
            yb = y_all[idx]
            logits, loss = model(xb, yb, weight=weight_t)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total_loss += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(1) == yb).sum())
            bar.update(len(idx))
        history["loss"].append(total_loss / n)
        history["accuracy"].append(correct / n)
        history["epoch_s"].append(time.perf_counter() - t0)
        bar.set_postfix(epoch=epoch + 1, loss=f"{total_loss / n:.3f}", acc=f"{correct / n:.3f}")
    bar.close()
    seconds = time.perf_counter() - start
    cpu_seconds = time.thread_time() - start_cpu  # leaves out the waits for a core
    trained = TrainedRecogniser(
        model=model,
        feature_config=feature_config,
        train_config=train_config,
        activities=tuple(activities),
        data_fingerprint=windows.fingerprint,
        n_windows=n,
        history=history,
        class_prior=class_prior(labelled.y, n_classes),
    )
    trained.metrics = {
        "train_s": seconds,
        "train_cpu_s": cpu_seconds,
        "train_windows_per_s": train_config.epochs * n / seconds,
        **training_metrics(trained, labelled, train_config.seed),
    }
    return trained


def training_metrics(trained: TrainedRecogniser, windows: WindowSet, seed: int) -> dict:
    """Accuracies (pair, verb, target) of the trained model on a sample of its training windows."""
    rng = np.random.default_rng(seed + 1)
    pick = np.sort(rng.choice(len(windows), size=min(len(windows), NORM_SAMPLE_WINDOWS),
                              replace=False))
    probs = trained.predict_proba(windows.x(pick))
    y = windows.y[pick]
    k = trained.feature_config.n_target_slots + 1
    verb_p, target_p = marginals(probs)
    return {
        "train_sample_windows": int(len(pick)),
        "train_accuracy_pair": float(np.mean(probs.argmax(1) == y)),
        "train_accuracy_verb": float(np.mean(verb_p.argmax(1) == y // k)),
        "train_accuracy_target": float(np.mean(target_p.argmax(1) == y % k)),
    }


# --- checkpoint --------------------------------------------------------------------------
_CARD_KEYS = ("format", "package_version", "feature_config", "window_steps", "classes",
              "model_config", "train_config", "normalisation", "class_mask", "activities",
              "data_fingerprint", "n_windows", "metrics", "history", "command", "weights_sha256")


def card_of(trained: TrainedRecogniser, command: str = "", extra: dict | None = None) -> dict:
    """The JSON card of a trained recogniser (without the weights' hash)."""
    m = trained.model
    return {
        "format": CARD_FORMAT,
        "package_version": __version__,
        "feature_config": trained.feature_config.to_json(),
        "window_steps": trained.feature_config.window_steps,
        "classes": list(trained.class_names),
        "model_config": m.config.to_json(),
        "train_config": asdict(trained.train_config),
        "normalisation": {
            "mean": m.feature_mean.tolist(),
            "std": m.feature_std.tolist(),
            "features": list(trained.feature_config.feature_names()),
        },
        "class_mask": m.class_mask.tolist(),
        "activities": list(trained.activities),
        "data_fingerprint": trained.data_fingerprint,
        "n_windows": trained.n_windows,
        "metrics": trained.metrics | (extra or {}),
        "history": trained.history,
        "command": command,
    } | ({} if trained.class_prior is None else {"class_prior": [
        round(float(v), 8) for v in trained.class_prior]})


def _parameters(model) -> dict:
    buffers = {"feature_mean", "feature_std", "class_mask"}
    return {k: v.detach().contiguous() for k, v in model.state_dict().items() if k not in buffers}


def save_run(trained: TrainedRecogniser, out_dir: Path, command: str = "",
             extra: dict | None = None, plot: bool = True) -> Path:
    """Writes the run folder (weights, card, loss plot) atomically; returns it."""
    from safetensors.torch import save

    weights = save(_parameters(trained.model), metadata={"format": CARD_FORMAT})
    card = card_of(trained, command, extra)
    card["weights_sha256"] = hashlib.sha256(weights).hexdigest()
    out_dir = Path(out_dir)
    with atomic_directory(out_dir) as tmp:
        (tmp / WEIGHTS_FILE).write_bytes(weights)
        write_text_atomic(tmp / CARD_FILE, json.dumps(card, indent=2) + "\n")
        if plot and trained.history.get("loss"):
            plot_history(trained.history, tmp / LOSS_PLOT_FILE)
    return out_dir


def plot_history(history: dict, path: Path) -> None:
    """The loss and accuracy per epoch as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = np.arange(1, len(history["loss"]) + 1)
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.plot(epochs, history["loss"], "o-", label="weighted cross-entropy")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss")
    ax2 = ax.twinx()
    ax2.plot(epochs, history["accuracy"], "s--", color="C1", label="pair accuracy")
    ax2.set_ylabel("training accuracy (dropout on)")
    ax.set_title("recogniser training")
    fig.legend(loc="upper center", bbox_to_anchor=(0.5, 0.9), fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def read_card(run_dir: Path) -> dict:
    """The card of a run folder, checked for format and keys."""
    path = Path(run_dir) / CARD_FILE
    if not path.is_file():
        raise RecognitionError(f"{run_dir}: no {CARD_FILE}; a recogniser run holds "
                               f"{CARD_FILE} and {WEIGHTS_FILE}")
    try:
        card = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise RecognitionError(f"{path} line {e.lineno} column {e.colno}: {e.msg}; must be a "
                               f"JSON object (a {CARD_FORMAT} card)") from None
    except UnicodeDecodeError as e:
        raise RecognitionError(
            f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); must be UTF-8 JSON"
        ) from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        got = card.get("format") if isinstance(card, dict) else type(card).__name__
        raise RecognitionError(f"{path}: format is {got!r}; expected '{CARD_FORMAT}'")
    missing = [k for k in _CARD_KEYS if k not in card]
    if missing:
        raise RecognitionError(f"{path}: lacks {allowed(missing)}; a {CARD_FORMAT} card needs "
                               f"{allowed(_CARD_KEYS)}")
    for key in ("package_version", "command"):
        if not isinstance(card[key], str):
            raise _field_error(str(path), key, card[key], "a string")
    return card


def _field_error(where: str, key: str, value, expected: str) -> RecognitionError:
    shown = repr(value)
    shown = shown if len(shown) <= 80 else shown[:77] + "..."
    return RecognitionError(f"{where}: {key} is {shown}; expected {expected}")


def _is_int(value, low: int = 0) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _card_configs(card: dict, where: str):
    """The card's feature, network and training configs, checked against each other and its
    classes, activities, counts and weights hash (RecognitionError naming the field)."""
    from gaze_autonomy.recognition.model import RecogniserConfig

    try:
        feature_config = FeatureConfig.from_json(card["feature_config"], f"{where} feature_config")
    except ConfigError as e:
        raise RecognitionError(str(e)) from None
    classes = list(feature_config.class_names)
    if card["classes"] != classes:
        raise _field_error(where, "classes", card["classes"],
                           f"its feature_config's {len(classes)} classes {classes}")
    if card["window_steps"] != feature_config.window_steps:
        raise _field_error(where, "window_steps", card["window_steps"],
                           f"its feature_config's {feature_config.window_steps}")
    want = RecogniserConfig(n_features=feature_config.n_features, n_classes=len(classes))
    got = card["model_config"]
    keys = set(want.to_json())
    if not isinstance(got, dict) or set(got) != keys:
        raise _field_error(where, "model_config", got, f"an object with keys {allowed(keys)}")
    for key in ("n_features", "n_classes", "lstm_hidden", "dense", "n_dense"):
        if not _is_int(got[key], 1) or got[key] > MAX_LAYER_SIZE:
            raise _field_error(where, f"model_config {key}", got[key],
                               f"an integer in 1 … {MAX_LAYER_SIZE}")
    if not isinstance(got["dropout"], int | float) or isinstance(got["dropout"], bool) or not (
        0 <= got["dropout"] < 1
    ):
        raise _field_error(where, "model_config dropout", got["dropout"], "a number in [0, 1)")
    model_config = RecogniserConfig(**got)
    if (model_config.n_features, model_config.n_classes) != (want.n_features, want.n_classes):
        raise RecognitionError(
            f"{where}: model_config has n_features {model_config.n_features}, n_classes "
            f"{model_config.n_classes}; its feature_config needs {want.n_features} and "
            f"{want.n_classes}"
        )
    got = card["train_config"]
    keys = {f.name for f in TrainConfig.__dataclass_fields__.values()}
    if not isinstance(got, dict) or set(got) - keys:
        raise _field_error(where, "train_config", got, f"an object with keys {allowed(keys)}")
    try:
        train_config = TrainConfig(**got)
        train_config.validate()
    except (ConfigError, TypeError) as e:
        raise RecognitionError(f"{where}: {e}") from None
    activities = card["activities"]
    if not isinstance(activities, list) or not activities or not all(
        isinstance(a, str) for a in activities
    ):
        raise _field_error(where, "activities", activities, "a non-empty list of activity names")
    if not _is_int(card["n_windows"]):
        raise _field_error(where, "n_windows", card["n_windows"], "an integer >= 0")
    for key in ("metrics", "history"):
        if not isinstance(card[key], dict):
            raise _field_error(where, key, card[key], "an object")
    if not isinstance(card["data_fingerprint"], str):
        raise _field_error(where, "data_fingerprint", card["data_fingerprint"], "a string")
    sha = card["weights_sha256"]
    if not (isinstance(sha, str) and len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
        raise _field_error(where, "weights_sha256", sha, "64 lowercase hex digits")
    return feature_config, model_config, train_config


def _card_normalisation(card: dict, where: str, model_config) -> tuple[np.ndarray, ...]:
    """The card's input normalisation (mean, std > 0, finite) and class mask, as arrays."""
    n, c = model_config.n_features, model_config.n_classes
    norm = card["normalisation"]
    if not isinstance(norm, dict) or not {"mean", "std"} <= set(norm):
        raise _field_error(where, "normalisation", norm, "an object with mean, std (features)")
    arrays = []
    for key, low in (("mean", -np.inf), ("std", 0.0)):
        v = norm[key]
        ok = isinstance(v, list) and len(v) == n and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in v
        )
        a = np.asarray(v, dtype=np.float64) if ok else None
        big = float(np.finfo(np.float32).max)
        if a is None or not np.all(np.abs(a) < big) or not np.all(a > low):  # NaN fails too
            what = "finite numbers" if key == "mean" else "finite numbers > 0"
            raise _field_error(where, f"normalisation {key}", v, f"a list of {n} {what}")
        arrays.append(a.astype(np.float32))
    mask = card["class_mask"]
    if not (isinstance(mask, list) and len(mask) == c and all(isinstance(m, bool) for m in mask)
            and any(mask)):
        raise _field_error(where, "class_mask", mask, f"a list of {c} true/false, one true")
    return (*arrays, np.asarray(mask, dtype=bool))


def load_run(
    run_dir: Path,
    expect_features: FeatureConfig | None = None,
    expect_activities: list[str] | tuple[str, ...] | None = None,
) -> TrainedRecogniser:
    """Loads a run folder without executing any of its content; checks it (module docstring)."""
    import torch
    from safetensors import SafetensorError
    from safetensors.torch import load

    from gaze_autonomy.recognition.model import Recogniser

    run_dir = Path(run_dir)
    card = read_card(run_dir)
    where = str(run_dir / CARD_FILE)
    feature_config, model_config, train_config = _card_configs(card, where)
    if expect_features is not None:
        _check_same_config(expect_features, feature_config, f"the features asked for ({where})")
    if expect_activities is not None and set(expect_activities) != set(card["activities"]):
        raise RecognitionError(
            f"{where}: the model was trained on activities {allowed(card['activities'])}; "
            f"asked for {allowed(expect_activities)}"
        )
    weights_path = run_dir / WEIGHTS_FILE
    if not weights_path.is_file():
        raise RecognitionError(f"{run_dir}: no {WEIGHTS_FILE}; a recogniser run holds "
                               f"{CARD_FILE} and {WEIGHTS_FILE}")
    data = weights_path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != card["weights_sha256"]:
        raise RecognitionError(
            f"{weights_path}: sha256 {digest[:12]}… differs from the {CARD_FILE}'s "
            f"weights_sha256 {card['weights_sha256'][:12]}…; expected the weights the card was "
            "written with (corrupted or replaced weights)"
        )
    try:
        tensors = load(data)
    except (SafetensorError, ValueError) as e:
        raise RecognitionError(f"{weights_path}: not a readable safetensors file ({e}); "
                               "must be the weights gaze-autonomy train wrote") from None
    model = Recogniser(model_config)
    expected = _parameters(model)
    if set(tensors) != set(expected) or any(
        tensors[k].shape != expected[k].shape for k in expected
    ):
        raise RecognitionError(
            f"{weights_path}: tensors {sorted((k, tuple(v.shape)) for k, v in tensors.items())} "
            f"do not fit the network of {CARD_FILE}'s model_config; expected "
            f"{sorted((k, tuple(v.shape)) for k, v in expected.items())}"
        )
    mean, std, mask = (torch.tensor(a) for a in _card_normalisation(card, where, model_config))
    model.load_state_dict(tensors | {"feature_mean": mean, "feature_std": std,
                                     "class_mask": mask})
    model.eval()
    return TrainedRecogniser(
        model=model,
        feature_config=feature_config,
        train_config=train_config,
        activities=tuple(card["activities"]),
        data_fingerprint=card["data_fingerprint"],
        n_windows=card["n_windows"],
        history=card["history"],
        metrics=card["metrics"],
        class_prior=_card_prior(card, where, mask.numpy()),
    )


def _card_prior(card: dict, where: str, mask: np.ndarray) -> np.ndarray | None:
    """The card's optional class_prior: C frequencies, > 0 exactly on the seen classes."""
    if "class_prior" not in card:
        return None
    v = card["class_prior"]
    c = len(mask)
    ok = isinstance(v, list) and len(v) == c and all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    a = np.asarray(v, dtype=np.float64) if ok else None
    if (a is None or not np.all(np.isfinite(a)) or np.any(a < 0)
            or abs(a.sum() - 1.0) > 1e-4 or not np.array_equal(a > 0, mask)):
        raise _field_error(where, "class_prior", v, f"a list of {c} frequencies summing to 1, "
                           "> 0 exactly where class_mask is true")
    return a


def resolve_activity_specs(spec: str | list[str]) -> list[str]:
    """Activity specs from 'all' (every shipped activity), a comma list or a list; each a
    shipped name or a path to an activity YAML file."""
    from gaze_autonomy.activity_objects import activity_names

    names = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    return activity_names() if names == ["all"] else [n for n in names if n]


def train_run(
    data_dir: Path,
    activities: str | list[str],
    out_dir: Path,
    feature_config: FeatureConfig | None = None,
    train_config: TrainConfig | None = None,
    subjects: list[str] | None = None,
    command: str = "",
    cache_dir: Path | None = None,
    progress: bool = True,
) -> TrainedRecogniser:
    """Loads the trials, trains on all their labelled windows, writes the run folder."""
    from gaze_autonomy.activity_objects import activity_objects
    from gaze_autonomy.features.dataset import load_trials, windows

    feature_config = feature_config or FeatureConfig()
    train_config = train_config or TrainConfig()
    specs = resolve_activity_specs(activities)
    trials = load_trials(data_dir, specs, feature_config, subjects=subjects,
                         cache_dir=cache_dir, progress=progress)
    ws = windows(trials, feature_config)
    names = tuple(activity_objects(s).name for s in specs)
    trained = train(ws, feature_config, train_config, progress=progress, activities=names)
    extra = {
        "n_trials": len(trials),
        "subjects": sorted({t.subject for t in trials}),
        "hand_sources": sorted({t.hand_source for t in trials}),
    }
    trained.metrics |= extra
    save_run(trained, out_dir, command=command)
    return trained


def summarize_run(trained: TrainedRecogniser, out_dir: Path) -> str:
    """A one-screen summary of a finished training run."""
    m = trained.metrics
    return (
        f"trained on {trained.n_windows} windows of {', '.join(trained.activities)} "
        f"({m.get('n_trials', '?')} trials, subjects {','.join(m.get('subjects', []))}) "
        f"in {m['train_s']:.0f} s ({m['train_windows_per_s']:.0f} windows/s)\n"
        f"final epoch: loss {trained.history['loss'][-1]:.3f}, pair accuracy "
        f"{trained.history['accuracy'][-1]:.3f} (dropout on); on a sample of the training "
        f"windows: pair {m['train_accuracy_pair']:.3f}, verb {m['train_accuracy_verb']:.3f}, "
        f"target {m['train_accuracy_target']:.3f}\nwrote {out_dir}/ ({WEIGHTS_FILE}, "
        f"{CARD_FILE}, {LOSS_PLOT_FILE})"
    )


def calibrate_run(run_dir: Path, data_dir: Path, cache_dir: Path | None = None,
                  progress: bool = True) -> np.ndarray:
    """Adds the class prior to a run whose card lacks it (trained before it was kept): the
    training windows are rebuilt from ``data_dir`` as the card says (activities, subjects,
    features, stride), checked against the card's data fingerprint, and their class
    frequencies written into the card (atomically; the weights are not touched)."""
    from gaze_autonomy.features.dataset import load_trials, windows

    run_dir = Path(run_dir)
    trained = load_run(run_dir)
    card = read_card(run_dir)
    where = str(run_dir / CARD_FILE)
    subjects = trained.metrics.get("subjects")
    trials = load_trials(Path(data_dir), list(trained.activities), trained.feature_config,
                         subjects=subjects, cache_dir=cache_dir, progress=progress)
    ws = windows(trials, trained.feature_config)
    if ws.fingerprint != trained.data_fingerprint:
        raise RecognitionError(
            f"{where}: data_fingerprint is {trained.data_fingerprint[:12]}…; {data_dir} "
            f"(subjects {allowed(subjects or ['all'])}) gives {ws.fingerprint[:12]}…; expected "
            "the data the model was trained on")
    labelled = training_labels(ws, trained.train_config)
    prior = class_prior(labelled.y, len(trained.class_names))
    card["class_prior"] = [round(float(v), 8) for v in prior]
    _card_prior(card, where, np.asarray(card["class_mask"], dtype=bool))
    write_text_atomic(run_dir / CARD_FILE, json.dumps(card, indent=2) + "\n")
    return prior
