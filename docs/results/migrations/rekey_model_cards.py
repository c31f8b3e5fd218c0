"""Re-key shipped model cards to the platform-robust data fingerprint, where their training
data are shown to be the data regenerated here.

Until 2026-12-24 a card's ``data_fingerprint`` hashed its training recordings' bytes
(``features.dataset.recording_fingerprint``); it now hashes what they say, numbers rounded
(``recording.fingerprint``), as the folds' keys do (``rekey_folds.py``). On a corpus
regenerated elsewhere by the same code and seed the old fingerprint could not be matched, and
``gaze-autonomy calibrate`` refused it. For each card this script rebuilds the training windows
from the corpus as the card says (activities, subjects, features, stride) and rewrites the
fingerprint only where they are the card's: the same number of windows and the same class
frequencies of the training labels (``class_prior``, kept to 8 decimals; thousands of windows
per class, a changed label moves one by ~1e-5). Nothing else in a card changes (its weights'
sha256 neither).

    python docs/results/migrations/rekey_model_cards.py CORPUS models/recogniser ... [--dry-run]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from gaze_autonomy.features.dataset import load_trials, windows
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.recognition.training import (
    CARD_FILE,
    class_prior,
    load_run,
    read_card,
    training_labels,
)


def rekey(run_dir: Path, corpus: Path, cache: Path | None, dry_run: bool) -> bool:
    trained = load_run(run_dir)
    card = read_card(run_dir)
    trials = load_trials(corpus, list(trained.activities), trained.feature_config,
                         subjects=trained.metrics.get("subjects"), cache_dir=cache,
                         progress=True)
    ws = windows(trials, trained.feature_config)
    labelled = training_labels(ws, trained.train_config)
    prior = np.round(class_prior(labelled.y, len(trained.class_names)), 8)
    same_n = len(labelled) == card["n_windows"]
    same_prior = card.get("class_prior") is not None and np.allclose(
        prior, card["class_prior"], atol=1e-8)
    print(f"{run_dir}: training windows {len(labelled)} (card {card['n_windows']}), class prior "
          f"{'equal' if same_prior else 'DIFFERENT'}; fingerprint "
          f"{card['data_fingerprint'][:12]}… -> {ws.fingerprint[:12]}…")
    if not (same_n and same_prior):
        print(f"{run_dir}: not the card's training data; left as it is")
        return False
    if not dry_run and card["data_fingerprint"] != ws.fingerprint:
        card["data_fingerprint"] = ws.fingerprint
        write_text_atomic(run_dir / CARD_FILE, json.dumps(card, indent=2) + "\n")
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("corpus", type=Path)
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--cache", type=Path, default=None)
    parser.add_argument("--dry-run", action="store_true")
    args = parser.parse_args()
    ok = [rekey(r, args.corpus, args.cache, args.dry_run) for r in args.runs]
    raise SystemExit(0 if all(ok) else 1)


if __name__ == "__main__":
    main()
