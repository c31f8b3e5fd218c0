"""Trigger rules scored on recorded closed-loop streams (``streams.py``).

The executor's own mode machine (``autonomy.modes.advance``) is fed each stream's recogniser
probabilities (60 Hz), with the gripper's content for ``allowable_only``. A fire the gripper's
content rules out is refused by the planner (no motion; not counted, as in the battery); one
that matches the operator's intent is taken as done at once; a wrong one is vetoed after the
operator's reaction time (``VETO_AFTER_S``), as the loop's operator does, so
``renormalise_after_veto`` acts as it would. Open loop: the world does not change with the
replayed fires (it changes with the intent trigger's, which the streams were recorded under),
so the figures rank rules rather than predict the battery.

Per rule: over the intended primitives (stretches with one intent, outside idle), the share
whose first fire is right, the share with a right fire at all, wrong fires per primitive and
the median latency from onset to the right fire; over idle gaze, fires per minute.

    python docs/studies/loop_trigger/replay.py --streams STREAMS \
        --out docs/studies/loop_trigger/results.json
"""

import argparse
import itertools
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from gaze_autonomy.autonomy.config import load_affordances, load_executor_config
from gaze_autonomy.autonomy.executor import pair_probabilities_by_name
from gaze_autonomy.autonomy.modes import Mode, ModeInputs, ModeState, advance
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.loop.signals import TABLE
from gaze_autonomy.recognition.predict import default_loop_model_dir
from gaze_autonomy.recognition.training import calibrate, load_run

VETO_AFTER_S = 0.6  # the operator's veto reaction (human/operator: reaction time + press)


def load_stream(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def prepared(stream: dict, affordances) -> list[tuple]:
    """Per sample: (t_s, {(verb, target): P}, the pairs the gripper's content rules out, the
    intent (verb, target), idle) — computed once per stream, not once per rule."""
    rows = []
    for i, t in enumerate(stream["t_s"]):
        p = pair_probabilities_by_name(stream["pair"][i], tuple(stream["slots"][i]))
        disallowed = affordances.disallowed(p, str(stream["held"][i]), TABLE)
        intent = (str(stream["intent_verb"][i]), str(stream["intent_target"][i]))
        rows.append((float(t), p, disallowed, intent, bool(stream["idle"][i])))
    return rows


def replay(rows: list[tuple], config) -> list[tuple]:
    """The fires of ``config`` on a :func:`prepared` stream: (t_s, pair, right, idle, intent)."""
    state, fires, veto_at = ModeState(), [], None
    for t, p, disallowed, intent, idle in rows:
        extra = {}
        if state.mode == Mode.PLANNING:
            # The planner refuses what the gripper's content rules out (no motion, no veto
            # needed, not an execution: the battery counts these apart too).
            extra["plan_ok"] = state.active not in disallowed
            if not extra["plan_ok"]:
                fires.pop()
        elif state.mode == Mode.EXECUTING:
            if veto_at is None:
                extra["execution"] = "finished"
            elif t >= veto_at:
                extra["veto"], veto_at = True, None
        new = advance(state, ModeInputs(t_s=t, probabilities=p, disallowed=disallowed,
                                        **extra), config)
        if new.mode == Mode.PLANNING and state.mode != Mode.PLANNING:
            right = new.active == intent and not idle
            fires.append((t, new.active, right, idle, intent))
            veto_at = None if right else t + VETO_AFTER_S
        state = new
    return fires


def segments(stream: dict):
    """(onset_s, end_s, intent) of each stretch with one intent outside idle."""
    key = [(v, g) if v and not idle else None for v, g, idle in
           zip(stream["intent_verb"], stream["intent_target"], stream["idle"], strict=True)]
    t = stream["t_s"]
    out, i = [], 0
    for k, group in itertools.groupby(range(len(key)), key=lambda j: key[j]):
        idx = list(group)
        if k is not None:
            out.append((float(t[idx[0]]), float(t[idx[-1]]), (str(k[0]), str(k[1]))))
        i += len(idx)
    return out


def score(streams: list[dict], rows: list[list[tuple]], config) -> dict:
    first_right = any_right = n_seg = wrong = 0
    latency, idle_fires, idle_s = [], 0, 0.0
    for stream, stream_rows in zip(streams, rows, strict=True):
        fires = replay(stream_rows, config)
        dt = np.diff(stream["t_s"], append=stream["t_s"][-1])
        idle_s += float(dt[stream["idle"]].sum())
        idle_fires += sum(1 for f in fires if f[3])
        for onset, end, _intent in segments(stream):
            inside = [f for f in fires if onset <= f[0] <= end and not f[3]]
            n_seg += 1
            first_right += bool(inside) and inside[0][2]
            right = [f for f in inside if f[2]]
            any_right += bool(right)
            wrong += sum(1 for f in (inside[:inside.index(right[0])] if right else inside))
            if right:
                latency.append((right[0][0] - onset) * 1e3)
    return {
        "primitives": n_seg,
        "first_fire_right": round(first_right / max(n_seg, 1), 3),
        "right_fire": round(any_right / max(n_seg, 1), 3),
        "wrong_before_right_per_primitive": round(wrong / max(n_seg, 1), 2),
        "latency_ms_median": round(float(np.median(latency)), 0) if latency else None,
        "idle_min": round(idle_s / 60.0, 2),
        "idle_fires_per_min": round(idle_fires / max(idle_s / 60.0, 1e-9), 2),
    }


# (name, calibrated, executor config changes)
RULES = (
    ("balanced", False, {}),
    ("balanced+allowable", False, {"allowable_only": True}),
    ("calibrated", True, {}),
    ("calibrated+allowable", True, {"allowable_only": True}),
)
GRID = {"threshold": (0.5, 0.6, 0.7, 0.8), "dwell_s": (0.25, 0.5, 1.0)}


def settled(rows: list[tuple], settle_s: float) -> list[tuple]:
    """``rows`` with every pair at 0 for ``settle_s`` after each change of the intent (where
    the recorded world showed the last primitive done): the executor's ``settle_s``, replayed
    open loop (the replay takes a right fire as done at once, so the executor's own rule,
    keyed to its primitive's end, would settle after the fire, not after the world's end)."""
    out, last, changed_s = [], None, -np.inf
    for t, p, disallowed, intent, idle in rows:
        if intent != last:
            last, changed_s = intent, t
        if t - changed_s < settle_s:
            p = dict.fromkeys(p, 0.0)
        out.append((t, p, disallowed, intent, idle))
    return out


SETTLE_S = (0.0, 0.5, 1.0, 1.25, 1.5, 2.0)


def calibrated(stream: dict, prior: np.ndarray) -> dict:
    """``stream`` with its pair probabilities calibrated (the adapter's verb-major verb × slot
    order is the card's class order)."""
    return stream | {"pair": calibrate(stream["pair"], prior).astype(float)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--streams", type=Path, required=True)
    ap.add_argument("--model", type=Path, help="the recogniser the streams were recorded "
                    "with (default: models/recogniser_loop), for its class prior")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--only", choices=("grid", "settle"), help="score only the threshold / "
                    "dwell grid or only the settle times (the other part kept from --out)")
    args = ap.parse_args()
    paths = sorted(args.streams.glob("*.npz"))
    streams = [load_stream(p) for p in paths]
    model = args.model or default_loop_model_dir()
    if any(Path(str(s["model"])).resolve() != Path(model).resolve() for s in streams):
        raise SystemExit(f"--model {model}: the streams were recorded with "
                         f"{sorted({str(s['model']) for s in streams})}")
    prior = load_run(model).require_prior()
    # The executor's own settle would act after each replayed fire: settled() replays it.
    base, affordances = replace(load_executor_config(), settle_s=0.0), load_affordances()
    results = {"streams": [p.name for p in paths], "model": str(model),
               "veto_after_s": VETO_AFTER_S, "rules": {}, "settle": {}}
    if args.only and args.out.is_file():
        results |= {k: v for k, v in json.loads(args.out.read_text()).items()
                    if k in ("rules", "settle")}
    rows = {False: [prepared(s, affordances) for s in streams],
            True: [prepared(calibrated(s, prior), affordances) for s in streams]}
    for name, calibrate_it, change in RULES if args.only != "settle" else ():
        for threshold, dwell in itertools.product(*GRID.values()):
            config = replace(base, **change, threshold=threshold, dwell_s=dwell,
                             hysteresis=min(base.hysteresis, threshold - 0.05))
            key = f"{name} threshold={threshold:g} dwell_s={dwell:g}"
            results["rules"][key] = score(streams, rows[calibrate_it], config)
            print(key, results["rules"][key], flush=True)
    for settle_s in SETTLE_S if args.only != "grid" else ():
        # The shipped rule on calibrated output, settling after each end.
        key = f"calibrated settle_s={settle_s:g}"
        results["settle"][key] = score(streams, [settled(r, settle_s) for r in rows[True]], base)
        print(key, results["settle"][key], flush=True)
    write_text_atomic(args.out, json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
