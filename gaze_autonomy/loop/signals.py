"""The closed loop's glue as pure functions: what one part outputs, in the form the next reads.

The systems in :mod:`gaze_autonomy.loop.systems` only move values between ports and these
functions, so a test can check every mapping on fixed inputs without a diagram.

- The recogniser's 16 pair classes (verb-major; targets Object 1 … 3 by gaze frequency, then
  the support surface, in the FeatureExtractor's ``object_order`` of that step) → the
  executor's ``pair_probabilities`` (4 verbs × S = 4 slots) and ``target_names`` (the object
  in each slot; 'table' for the support surface, '' for an empty slot).
- The operator's ``intent`` → the same two, one-hot, from its go time on (the ``intent``
  trigger: the upper bound).
- The recipe's subverb for a manipulation (the recogniser names a verb and an object, not
  *how*: stir or scoop with a spoon in the pitcher): the next manipulation of the held object
  on that target in the activity's script that the executor's records have not done yet.
- The robot's grasp → the hand-object features: the gripper's object in the operator's
  dominant hand's slot, the other hand empty.
- The executor's pending primitive → the operator's ``proposal`` [verb index, target column].
"""

import math

import numpy as np

from gaze_autonomy.errors import ConfigError, allowed
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.catalogue import SUPPORT_SURFACE_NAME

EXECUTOR_SLOTS = 4  # Object 1 … 3 and the support surface (the executor's target_slots)
TABLE = SUPPORT_SURFACE_NAME
SUPPORT_CLASS = "support_surface"
INTENT_FIELDS = ("index", "verb", "target", "held", "subverb", "onset_s", "go_s", "recovery")


def class_slots(class_names, n_slots: int = EXECUTOR_SLOTS) -> np.ndarray:
    """(C, 2) [verb index, executor slot] of each recogniser class ('reach:object_1' …
    'manipulate:support_surface'); slot -1 for an object class beyond the executor's slots.

    Object k goes to slot k - 1, the support surface to the last slot (n_slots - 1)."""
    out = np.full((len(class_names), 2), -1, dtype=int)
    for c, name in enumerate(class_names):
        verb, _, target = str(name).partition(":")
        if verb not in VERBS:
            raise ConfigError(f"recogniser class '{name}': verb must be {allowed(VERBS)}")
        out[c, 0] = VERBS.index(verb)
        if target == SUPPORT_CLASS:
            out[c, 1] = n_slots - 1
        elif target.startswith("object_") and target[7:].isdigit():
            k = int(target[7:])
            out[c, 1] = k - 1 if 1 <= k < n_slots else -1
        else:
            raise ConfigError(
                f"recogniser class '{name}': target must be object_<k> or {SUPPORT_CLASS}")
    return out


def recogniser_to_executor(pair: np.ndarray, slots: np.ndarray, object_order,
                           n_slots: int = EXECUTOR_SLOTS):
    """The executor's (pair_probabilities (4·S,), target_names (S,)) from the recogniser's.

    ``pair`` (C,) the recogniser's ``pair_probabilities`` (NaN when invalid: passed on, the
    executor counts NaN as 0); ``slots`` from :func:`class_slots`; ``object_order`` the
    FeatureExtractor's (Object 1 … n, then the support surface; '' for an absent slot).
    """
    p = np.zeros((len(VERBS), n_slots))
    keep = slots[:, 1] >= 0
    p[slots[keep, 0], slots[keep, 1]] = np.asarray(pair, dtype=float)[keep]
    objects = tuple(object_order[:-1]) if len(object_order) else ()
    names = tuple(objects[k] if k < len(objects) else "" for k in range(n_slots - 1))
    return p.ravel(), names + (TABLE,)


def intent_to_executor(intent, t_s: float, object_names, subverbs,
                       n_slots: int = EXECUTOR_SLOTS):
    """(pair_probabilities, target_names, subverb) that the operator's intent asks for now.

    ``intent`` (8) is the SimulatedOperator's port (fields :data:`INTENT_FIELDS`): its pair
    gets probability 1 from ``go_s`` on, while ``index`` >= 0 (else nothing is asked);
    the target column is an object in ``object_names`` order, or the table after them.
    """
    p = np.zeros((len(VERBS), n_slots))
    names = ("",) * n_slots
    intent = np.asarray(intent, dtype=float)
    index, verb, column, _, subverb = (int(v) if math.isfinite(v) else -1 for v in intent[:5])
    go_s = intent[6]
    if index < 0 or verb < 0 or column < 0 or not (math.isfinite(go_s) and t_s >= go_s):
        return p.ravel(), names, ""
    target = object_names[column] if column < len(object_names) else TABLE
    p[verb, 0] = 1.0
    names = (target,) + ("",) * (n_slots - 1)
    return p.ravel(), names, (subverbs[subverb] if 0 <= subverb < len(subverbs) else "")


def script_manipulations(primitives) -> tuple:
    """((held, target, subverb), …) of the manipulations in an activity's script, in order."""
    return tuple((p.held, p.target, p.subverb) for p in primitives if p.verb == "manipulate")


def script_subverbs(script: tuple, records, held: str, target: str) -> tuple:
    """The recipe's manipulations of ``target`` with ``held`` not done yet, in order.

    The script's manipulations of ``target`` with ``held`` (from :func:`script_manipulations`)
    are taken in order, each once the executor has done one with that subverb (``records``
    with outcome 'done', any post-condition): pitcher + spoon is stir, then scoop, then scoop
    in the powdered drink. A manipulation done that is not the next one (a stir fired again
    while the recipe waits for a drop) does not count, so the recipe never runs ahead of
    what was done. () when the script has no (more) such manipulation or nothing is held."""
    if not held or not target:
        return ()
    planned = [s for h, t, s in script if h == held and t == target]
    k = 0
    for r in records:
        if (k < len(planned) and r.verb == "manipulate" and r.outcome == "done"
                and r.held == held and r.target == target and r.subverb == planned[k]):
            k += 1
    return tuple(planned[k:])


def hand_objects_from_grasp(held_index: int, station_names, activity_objects,
                            dominant_hand: str) -> np.ndarray:
    """(left, right) hand objects as positions in ``activity_objects`` (-1 empty): the
    gripper's object (``held_index`` in ``station_names``, -1 none) in the dominant hand."""
    out = np.array([-1.0, -1.0])
    if 0 <= held_index < len(station_names) and station_names[held_index] in activity_objects:
        out[0 if dominant_hand == "left" else 1] = activity_objects.index(
            station_names[held_index])
    return out


def proposal_from_primitive(text: str, object_names) -> np.ndarray:
    """[verb index, target column] of the executor's ``current_primitive`` text
    ("manipulate pitcher (stir)"; the table is column len(object_names)); NaN when none."""
    words = str(text).split()
    if len(words) < 2 or words[0] not in VERBS:
        return np.full(2, np.nan)
    target = words[1]
    if target == TABLE:
        column = len(object_names)
    elif target in object_names:
        column = list(object_names).index(target)
    else:
        return np.full(2, np.nan)
    return np.array([float(VERBS.index(words[0])), float(column)])


def table_run(run: np.ndarray, hit: np.ndarray, on_table: bool) -> np.ndarray:
    """The current run of consecutive gaze samples on the table, [sum of hits (3), count]:
    ``hit`` added while ``on_table``, the run started again (empty) when not."""
    if not on_table:
        return np.zeros(4)
    return np.concatenate([np.asarray(run[:3], dtype=float) + hit, [run[3] + 1.0]])
