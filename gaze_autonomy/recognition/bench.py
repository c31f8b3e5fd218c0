"""Benchmark figures of the recogniser.

Workload: the gaze benchmark's 60 s synthetic powdered-drink recording
(:func:`gaze_autonomy.gaze.bench.bench_workload`) played through the whole online pipeline
(:func:`pipeline.build_pipeline`: reconstructor, gaze sensor, feature extractor, recogniser);
the network is the bundled model when it is there, else an untrained one of the same shape
(the cost does not depend on the weights). Torch runs one thread, as the recogniser sets it.

- ``pipeline_step_us_p50`` / ``_p99``: one whole 60 Hz step — ``Simulator.AdvanceTo`` over
  one gaze sample: the playback's outputs, the ray, the gaze object, GOA and GOAS, the
  features, the LSTM and the filter, i.e. every system's own update event in the diagram;
  timed in a run of its own, nothing done between the steps.
- ``recogniser_step_us_p50`` / ``_p99``: the recogniser's update alone, evaluated on its
  context in the diagram (``EvalUniquePeriodicDiscreteUpdate``) after each step of a second
  run; ``features_step_us_p50`` / ``_p99`` the same for the FeatureExtractor.
- ``torch_call_us_p50`` / ``_p99``: the plain torch call of the same network on the same
  window, in the same run (the baseline the recogniser's figure is read against).
- ``train_windows_per_s``: :func:`training.train` throughput, one process, one thread, batch
  128, one epoch on windows of the same recording (seeded labels; the cost does not depend on
  them), the process's second call: the first pays once what a fold's 20 epochs pay once
  (oneDNN's LSTM primitives, ~0.1 s, 10–15 % of this epoch), ``_first_call`` its figure;
  ``train_windows_per_cpu_s`` the second call's in the thread's CPU time.
- ``loso_fold_s``: one leave-one-subject-out fold on one activity, estimated as
  20 epochs × ``LOSO_FOLD_WINDOWS`` / ``train_windows_per_s`` (the fold's 9 subjects × 4
  trials of the default corpus's powdered drink hold 66,186 labelled windows on average);
  ``loso_10_folds_min`` is ten folds on two such processes at once.

On a shared machine other processes inflate whole stretches of time; the figures are those
of the run, and ``*_best_block`` medians of the quietest 600-step block are given beside, and
``pipeline_step_cpu_us_*`` / ``recogniser_step_cpu_us_*``: the same steps in this thread's
CPU time (``time.thread_time_ns``), which leaves out the time the thread waited for a core.
"""

import time

import numpy as np

LOSO_FOLD_WINDOWS = 66_200
TRAIN_WINDOWS = 6_400
BLOCK_STEPS = 600


def _trained(feature_config):
    from gaze_autonomy.recognition.model import Recogniser, RecogniserConfig, set_seed
    from gaze_autonomy.recognition.predict import default_model_dir
    from gaze_autonomy.recognition.training import TrainConfig, TrainedRecogniser, load_run

    if (default_model_dir() / "card.json").is_file():
        return load_run(default_model_dir()), "bundled"
    set_seed(0)
    model = Recogniser(RecogniserConfig(n_features=feature_config.n_features))
    return TrainedRecogniser(model, feature_config, TrainConfig()), "untrained"


def _percentiles(figures: dict, name: str, us: np.ndarray) -> None:
    figures[f"{name}_us_p50"] = round(float(np.percentile(us, 50)), 1)
    figures[f"{name}_us_p99"] = round(float(np.percentile(us, 99)), 1)
    blocks = [us[s : s + BLOCK_STEPS] for s in range(0, len(us) - BLOCK_STEPS + 1, BLOCK_STEPS)]
    if blocks:
        figures[f"{name}_us_p50_best_block"] = round(float(min(map(np.median, blocks))), 1)


def _step_figures(figures: dict, quick: bool) -> None:
    import torch
    from pydrake.systems.analysis import Simulator

    from gaze_autonomy.activity_objects import activity_objects
    from gaze_autonomy.features.config import FeatureConfig
    from gaze_autonomy.gaze.bench import ACTIVITY, bench_workload
    from gaze_autonomy.recognition.pipeline import build_pipeline

    recording, _ = bench_workload(duration_s=20.0 if quick else 60.0)
    trained, which = _trained(FeatureConfig())
    pipe = build_pipeline(recording, None, trained, activity_objects(ACTIVITY))
    n = len(recording.gaze.t_s) - 1
    warm = 60  # the first second: caches, oneDNN primitive creation

    # The pipeline alone, as it runs: nothing between its steps. Timed in the same loop as
    # the figures below, each step followed by a second evaluation of two systems and a
    # plain torch call, it measured the step after work the loop does not do (CPU p50
    # 556-602 against 505-521 µs alone on this machine loaded, 876-966 against 818-902
    # quiet, where the machine's drift is as large: docs/studies/pipeline_step/).
    simulator = Simulator(pipe.diagram)
    extractor_ctx = pipe.extractor.GetMyContextFromRoot(simulator.get_mutable_context())
    window_port = pipe.extractor.GetOutputPort("window")
    step, step_cpu = [], []
    for k in range(n):
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        simulator.AdvanceTo(k * pipe.period_s + pipe.period_s / 2)
        c1, t1 = time.thread_time_ns(), time.perf_counter_ns()
        # Only steps with a window run the network: those are the ones that count.
        if np.isfinite(window_port.Eval(extractor_ctx)).all():
            step.append((t1 - t0) / 1e3)
            step_cpu.append((c1 - c0) / 1e3)

    # Each system's update alone, evaluated on its context in the diagram after each step
    # of a second run, beside the plain torch call of the same network on the same window.
    simulator = Simulator(pipe.diagram)
    root = simulator.get_mutable_context()
    rec_ctx = pipe.recogniser.GetMyContextFromRoot(root)
    ex_ctx = pipe.extractor.GetMyContextFromRoot(root)
    shape = (1, trained.feature_config.window_steps, trained.feature_config.n_features)
    rec_us, ex_us, torch_us, rec_cpu = [], [], [], []
    model = trained.model.eval()
    for k in range(n):
        simulator.AdvanceTo(k * pipe.period_s + pipe.period_s / 2)
        c1, t1 = time.thread_time_ns(), time.perf_counter_ns()
        pipe.recogniser.EvalUniquePeriodicDiscreteUpdate(rec_ctx)
        c2, t2 = time.thread_time_ns(), time.perf_counter_ns()
        pipe.extractor.EvalUniquePeriodicDiscreteUpdate(ex_ctx)
        t3 = time.perf_counter_ns()
        window = window_port.Eval(ex_ctx)
        if np.isfinite(window).all():
            x = torch.from_numpy(window.astype(np.float32).reshape(shape))
            t4 = time.perf_counter_ns()
            with torch.inference_mode():
                torch.softmax(model(x)[0], dim=-1)
            torch_us.append((time.perf_counter_ns() - t4) / 1e3)
            rec_us.append((t2 - t1) / 1e3)
            ex_us.append((t3 - t2) / 1e3)
            rec_cpu.append((c2 - c1) / 1e3)
    for name, values in (("pipeline_step", step), ("recogniser_step", rec_us),
                         ("features_step", ex_us), ("torch_call", torch_us),
                         ("pipeline_step_cpu", step_cpu), ("recogniser_step_cpu", rec_cpu)):
        _percentiles(figures, name, np.array(values[warm:]))
    figures["recogniser_bench_model"] = which
    figures["recogniser_bench_steps"] = len(step) - warm


def _train_figures(figures: dict, quick: bool) -> None:
    from gaze_autonomy.activity_objects import activity_objects
    from gaze_autonomy.features.config import FeatureConfig
    from gaze_autonomy.features.dataset import trial_features, windows
    from gaze_autonomy.gaze.bench import ACTIVITY, bench_workload
    from gaze_autonomy.recognition.training import TrainConfig, train

    config = FeatureConfig()
    recording, _ = bench_workload(duration_s=60.0)
    trial = trial_features(recording, activity_objects(ACTIVITY), config)
    ws = windows([trial], config, labelled_only=False)
    rng = np.random.default_rng(0)
    count = min(len(ws), 1_280 if quick else TRAIN_WINDOWS)
    ws = ws.subset(np.arange(len(ws)) < count)
    ws.y = rng.integers(0, len(config.class_names), size=len(ws))
    first = train(ws, config, TrainConfig(epochs=1), progress=False)
    trained = train(ws, config, TrainConfig(epochs=1), progress=False)
    rate = trained.metrics["train_windows_per_s"]
    figures["train_windows_per_s"] = round(float(rate), 0)
    figures["train_windows_per_s_first_call"] = round(first.metrics["train_windows_per_s"], 0)
    figures["train_windows_per_cpu_s"] = round(len(ws) / trained.metrics["train_cpu_s"], 0)
    figures["loso_fold_s"] = round(20 * LOSO_FOLD_WINDOWS / rate, 0)
    figures["loso_10_folds_min"] = round(5 * 20 * LOSO_FOLD_WINDOWS / rate / 60, 1)


def run(figures: dict, quick: bool = False) -> None:
    """Adds the step figures (pipeline, recogniser, features, torch) and the training ones."""
    _step_figures(figures, quick)
    _train_figures(figures, quick)
