"""Subcommands of the recogniser: ``train`` (a run folder), ``predict`` (over a recording) and
``calibrate`` (adds the class prior to a run trained before it was kept)."""

import shlex
from pathlib import Path


def _train_command(args) -> str:
    """The command line that repeats this run (defaults left out), for the card."""
    words = ["gaze-autonomy", "train", "--data", args.data, "--activities", args.activities,
             "--features", args.features, "--window", str(args.window), "--epochs",
             str(args.epochs), "--seed", str(args.seed)]
    for flag, value, default in (("--lr", args.lr, 1e-3), ("--threads", args.threads, 1),
                                 ("--stride", args.stride, 1), ("--subjects", args.subjects, None),
                                 ("--hands", args.hands, "both"),
                                 ("--gaze-cone-deg", args.gaze_cone_deg, 0.0)):
        if value != default:
            words += [flag, str(value)]
    return shlex.join(words + ["--out", args.out])


def _cmd_train(args) -> int:
    from gaze_autonomy.features.config import FeatureConfig, parse_features
    from gaze_autonomy.io_atomic import check_output_dir
    from gaze_autonomy.recognition.training import TrainConfig, summarize_run, train_run

    check_output_dir(Path(args.out), "--out")  # before the training, not after it

    feature_config = FeatureConfig(features=parse_features(args.features),
                                   window_steps=args.window, hands=args.hands,
                                   gaze_cone_deg=args.gaze_cone_deg)
    train_config = TrainConfig(epochs=args.epochs, seed=args.seed, lr=args.lr,
                               threads=args.threads, window_stride=args.stride)
    subjects = args.subjects.split(",") if args.subjects else None
    trained = train_run(
        Path(args.data), args.activities, Path(args.out), feature_config, train_config,
        subjects=subjects, command=_train_command(args),
        cache_dir=Path(args.cache) if args.cache else None,
    )
    print(summarize_run(trained, Path(args.out)))
    return 0


def _cmd_predict(args) -> int:
    from gaze_autonomy.io_atomic import check_output_file
    from gaze_autonomy.recognition.predict import predict_recording, summarize_prediction

    check_output_file(Path(args.out), "--out")

    trial, pred = predict_recording(
        Path(args.recording), Path(args.out), Path(args.model) if args.model else None,
        activity=args.activity,
    )
    print(summarize_prediction(trial, pred))
    print(f"wrote {args.out} ({len(trial)} rows)")
    return 0


def _cmd_calibrate(args) -> int:
    from gaze_autonomy.recognition.training import calibrate_run

    prior = calibrate_run(Path(args.model), Path(args.data),
                          Path(args.cache) if args.cache else None)
    seen = int((prior > 0).sum())
    print(f"wrote the class prior of {seen} seen classes into {args.model}/card.json "
          f"(largest {prior.max():.3f}, smallest seen {prior[prior > 0].min():.4f})")
    return 0


def register(subparsers) -> None:
    """Adds ``train``, ``predict`` and ``calibrate`` to the ``gaze-autonomy`` parser."""
    p = subparsers.add_parser(
        "train",
        help="train the action-primitive recogniser on a folder of recordings",
        description=(
            "Trains the paper's LSTM (64) → 3 × dense (30) → 16 verb × target pairs on every "
            "labelled window of the chosen activities' trials (Adam, batch 128, class-weighted "
            "cross-entropy, dropout 0.3). Writes RUN/model.safetensors, RUN/card.json and "
            "RUN/loss.png."
        ),
    )
    p.add_argument("--data", required=True, help="folder of recording@1 trials")
    p.add_argument("--activities", default="all",
                   help="'all' or comma-separated activity names or activity YAML paths")
    p.add_argument("--features", default="all",
                   help="'all' or a comma list of HO, GO, GOA, GOAS (default all)")
    p.add_argument("--window", type=int, default=75, help="window w in steps (default 75)")
    p.add_argument("--epochs", type=int, default=20, help="epochs (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--stride", type=int, default=1,
                   help="train on every k-th labelled window (default 1: all, the paper's)")
    p.add_argument("--subjects", help="comma-separated subject ids to train on (default all)")
    p.add_argument("--hands", default="both", choices=("both", "dominant"),
                   help="hand objects of both hands (default, the paper's) or the dominant "
                        "hand's alone (the closed loop's: the gripper is the only acting hand)")
    p.add_argument("--gaze-cone-deg", type=float, default=0.0,
                   help="the gaze object's angular tolerance in degrees: where the exact ray "
                        "meets the table or nothing, an object within this cone is the gaze "
                        "object (default 0: the paper's exact ray); kept in the card and used "
                        "wherever the model runs")
    p.add_argument("--cache", help="folder for cached per-trial features")
    p.add_argument("--out", required=True, help="run folder to write")
    p.set_defaults(func=_cmd_train)

    p = subparsers.add_parser(
        "predict",
        help="run a recogniser over a recording, one CSV row per gaze sample",
        description=(
            "Rows: t, valid, the mode-filtered verb and target (object name or the support "
            "surface's name), confidence, the verb and target marginals, and label_verb / "
            "label_target where the recording has labels (the paper's label rule)."
        ),
    )
    p.add_argument("recording", help="a recording@1 folder")
    p.add_argument("--model", help="run folder (default: the bundled models/recogniser)")
    p.add_argument("--activity",
                   help="activity name or YAML path whose objects are indexed "
                        "(default: the recording's meta.activity)")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.set_defaults(func=_cmd_predict)

    p = subparsers.add_parser(
        "calibrate",
        help="add the training class frequencies to a recogniser run trained before they "
             "were kept",
        description=(
            "Rebuilds the run's training windows from DIR as its card says (activities, "
            "subjects, features, stride), checks them against the card's data fingerprint and "
            "writes their class frequencies into card.json (class_prior), which calibrated "
            "output (the closed loop's trigger) needs. The weights are not touched."
        ),
    )
    p.add_argument("--model", required=True, help="recogniser run folder")
    p.add_argument("--data", required=True, help="the recording@1 trials it was trained on")
    p.add_argument("--cache", help="folder for cached per-trial features")
    p.set_defaults(func=_cmd_calibrate)
