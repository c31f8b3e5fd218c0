"""The recogniser's output in the closed loop, recorded beside the operator's intent.

Runs an activity under the ``intent`` trigger (the operator's intent drives the executor, so
the activity gets done and every primitive is met) with the recogniser watching
(``build_loop_diagram(..., watch_recogniser=True)``), and records at each of the
recogniser's 60 Hz samples: the operator's intent (verb, target), whether the operator is
idle, the object in the gripper, the gaze object, and the recogniser's pair probabilities in
the executor's form (verb × slot, with the slots' object names), as the network gives them
(class-balanced, not calibrated: ``replay.py`` applies the card's class prior itself). These
streams are what a trigger rule sees; ``replay.py`` scores rules on them. The loop's
operators are from the operator seed family, never a corpus subject; the streams use operator
seeds other than the battery's (seed 0), so a rule chosen on them is tested on other people.

    python docs/studies/loop_trigger/streams.py --activities all --seeds 1,2 \
        --conditions none,idle --out STREAMS

Each stream is written atomically as ``STREAMS/<activity>__seed<S>__<condition>.npz``; a
rerun skips the ones already there.
"""

import argparse
import io
import time
from pathlib import Path

import numpy as np

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.io_atomic import write_bytes_atomic
from gaze_autonomy.loop.battery import IDLE_RUN_S, idle_operator_config
from gaze_autonomy.loop.diagram import build_loop_diagram
from gaze_autonomy.loop.run import CHUNK_S, DEFAULT_MAX_TIME_S, EventLog
from gaze_autonomy.loop.signals import TABLE
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.station import make_simulator


class StreamRecorder:
    """A ``parts.monitors`` entry: one row per recogniser sample (its state changed)."""

    def __init__(self, parts):
        self.parts = parts
        self.rows = {k: [] for k in ("t_s", "intent_verb", "intent_target", "idle", "held",
                                     "gaze_object", "pair", "slots")}
        self._last = None
        self._pair_port = parts.recogniser_adapter.GetOutputPort("pair_probabilities")
        self._names_port = parts.recogniser_adapter.GetOutputPort("target_names")
        self._go_port = parts.sensor.GetOutputPort("gaze_object_index")
        self._grasp = parts.station.GetOutputPort("grasp.state")

    def __call__(self, root):
        t = root.get_time()
        key = round(t * 60.0)
        if key == self._last:
            return []
        self._last = key
        op = self.parts.operator
        out = op.state(op.GetMyContextFromRoot(root)).out
        intent = np.asarray(out.intent, dtype=float)
        names = self.parts.object_names
        verb, target = "", ""
        if intent[0] >= 0:
            column = int(intent[2])
            verb, target = VERBS[int(intent[1])], (names[column] if column < len(names) else TABLE)
        ad_ctx = self.parts.recogniser_adapter.GetMyContextFromRoot(root)
        held = int(round(self._grasp.Eval(self.parts.station.GetMyContextFromRoot(root))[0]))
        go = int(round(self._go_port.Eval(self.parts.sensor.GetMyContextFromRoot(root))[0]))
        columns = self.parts.sensor_columns
        r = self.rows
        r["t_s"].append(t)
        r["intent_verb"].append(verb)
        r["intent_target"].append(target)
        r["idle"].append(bool(out.idle))
        r["held"].append(names[held] if 0 <= held < len(names) else "")
        r["gaze_object"].append(columns[go] if 0 <= go < len(columns) else "")
        r["pair"].append(np.asarray(self._pair_port.Eval(ad_ctx), dtype=float))
        r["slots"].append(tuple(self._names_port.Eval(ad_ctx)))
        return []


def record(activity: str, seed: int, condition: str, max_time_s: float | None = None) -> dict:
    options = {"operator_config": idle_operator_config()} if condition == "idle" else {}
    if max_time_s is None:
        max_time_s = IDLE_RUN_S if condition == "idle" else DEFAULT_MAX_TIME_S
    start = time.perf_counter()
    # The recogniser's own (class-balanced) output: replay.py calibrates it where asked.
    parts = build_loop_diagram(activity, "intent", seed, watch_recogniser=True, overlays=False,
                               calibrated=False, **options)
    recorder = StreamRecorder(parts)
    parts.monitors.append(recorder)
    log = EventLog(parts, start)
    simulator = make_simulator(parts.diagram, parts.handles, extra_monitor=log.observe)
    simulator.Initialize()
    context = simulator.get_mutable_context()
    while context.get_time() < max_time_s and not log.stopped:
        simulator.AdvanceTo(min(max_time_s, context.get_time() + CHUNK_S))
    r = recorder.rows
    n_slots = len(r["slots"][0]) if r["slots"] else 0
    return {
        "t_s": np.asarray(r["t_s"]), "intent_verb": np.asarray(r["intent_verb"]),
        "intent_target": np.asarray(r["intent_target"]), "idle": np.asarray(r["idle"]),
        "held": np.asarray(r["held"]), "gaze_object": np.asarray(r["gaze_object"]),
        "pair": np.asarray(r["pair"]).reshape(len(r["t_s"]), -1),
        "slots": np.asarray(r["slots"]).reshape(len(r["t_s"]), n_slots),
        "verbs": np.asarray(VERBS), "model": np.asarray(str(parts.model_dir)),
        "stopped": np.asarray(log.stopped), "wall_s": np.asarray(time.perf_counter() - start),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--activities", default="all")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--conditions", default="none,idle")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    acts = activity_names() if args.activities == "all" else args.activities.split(",")
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in (int(s) for s in args.seeds.split(",")):
        for condition in args.conditions.split(","):
            for act in acts:
                path = args.out / f"{act}__seed{seed}__{condition}.npz"
                if path.is_file():
                    continue
                stream = record(act, seed, condition)
                buf = io.BytesIO()
                np.savez_compressed(buf, **stream)
                write_bytes_atomic(path, buf.getvalue())
                print(path.name, len(stream["t_s"]), "samples,", f"{stream['wall_s']:.0f} s wall,",
                      stream["stopped"], flush=True)


if __name__ == "__main__":
    main()
