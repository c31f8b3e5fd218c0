"""The executor's mode machine: a pure function (state, inputs, config) -> state.

idle -> armed (one verb-target pair at or above ``threshold`` for ``dwell_s``; a pair counts
as gone only below ``threshold - hysteresis``) -> planning (at once, or on the operator's
confirm when ``confirm_required``) -> executing -> done / aborted. A refused plan returns to
idle with its reason. A veto drops an armed pair; veto or stop during planning or execution
aborts. While a reach is in its approach transit a different reach target that has dwelt
above threshold re-plans it (``retarget``; not in confirm mode). A pair that fired must fall below
``threshold - hysteresis`` before it can fire again, so a steady high probability triggers
a primitive once.

A reach whose target moves while it is still in its approach transit (``target_moved``) is
replanned the same way, to where the target is now.

A veto says "not that one": with ``renormalise_after_veto`` the vetoed pair counts as 0 until
its probability has stayed below ``threshold - hysteresis`` for ``veto_release_s`` (or for
``veto_max_s`` at most, however high it stays: a veto of the intended pair by mistake locked it
out while the operator kept looking at it, and every other pair was vetoed in turn; twice as
long for each time the same pair was vetoed since the last primitive was done: a wrong
"reach spray_bottle" fired again every 18 s after its 10 s hold, six times), and the
other pairs are divided by 1 - its probability (:func:`given_not`), so the next most likely
pair can fire: a recogniser that splits a lid and the pitcher it sits on 53 / 47 fires the
first, is vetoed, and the second becomes ~1. (Released at the first dip below the band, a
vetoed "reach mug" fired again 0.5 s after each of 30 vetoes while the operator looked
back at the spoon beside the mug.)

With ``allowable_only`` the pairs the world rules out (``ModeInputs.disallowed``: what the
gripper holds and the affordance table say cannot be done now) count as 0 and the rest are
renormalised the same way, before anything else: the trigger sees P(pair | allowable).

With ``confirm_after_vetoes`` = n > 0 the machine escalates to confirm mode on its own: after
n vetoes within ``confirm_window_s`` an armed pair waits for the operator's confirm (and no
reach is retargeted) until ``confirm_window_s`` has passed since the last veto
(:func:`needs_confirm`). Vetoes count only where they act (armed, planning, executing).

After a primitive is done no pair starts to dwell for ``settle_s`` (``ModeState.done_at_s``):
the recogniser's window (75 steps, 1.25 s) still holds the gaze that went with the primitive
just done, and a pair read from it fired wrong within a second of the end (41 % of the wrong
executions in the battery of 3cfc6b6 came within 1.5 s of a primitive's end). Not after an
abort: a veto wants the next most likely pair at once.

In confirm mode an armed pair is planned on a press of the confirm button that begins while
it is armed: a press held from before it armed was for what was shown before it
(``ModeState.confirm_held``). Waiting for the confirm it stays armed (shown) for
``confirm_hold_s`` at least, through a dip below threshold - hysteresis or another pair passing
it (not a veto or a stop): a proposal withdrawn before the operator's reaction time is never
answered.

A spent pair the executor says is a new act (``ModeInputs.renewed``: the manipulation just done
when its target's next act is another one, done where the held object is) is spent no more.

An armed pair the executor cannot plan yet (``ModeInputs.waiting``: a set-down before any
gaze point on the table) stays armed until it can, instead of being refused and spent.

NaN probabilities count as 0 (no pair is above threshold), so bad input gives no motion.
"""

import math
from dataclasses import dataclass, replace
from enum import Enum

from gaze_autonomy.autonomy.config import ExecutorConfig


class Mode(Enum):
    IDLE = 0
    ARMED = 1
    PLANNING = 2
    EXECUTING = 3
    DONE = 4
    ABORTED = 5


WAITING = (Mode.IDLE, Mode.DONE, Mode.ABORTED)


@dataclass(frozen=True)
class ModeState:
    mode: Mode = Mode.IDLE
    # The pair dwelling above threshold now, and since when.
    candidate: tuple | None = None
    candidate_since_s: float = 0.0
    # The pair being planned or executed.
    active: tuple | None = None
    # Pairs that fired (or were vetoed) and have not yet fallen below threshold - hysteresis.
    spent: frozenset = frozenset()
    # Pairs the operator vetoed (armed, planning or executing) and that have not yet fallen
    # below threshold - hysteresis: with ``renormalise_after_veto`` they count as 0 and the
    # other pairs are renormalised (module docstring).
    vetoed: frozenset = frozenset()
    # ((pair, t), …): since when each vetoed pair has been below threshold - hysteresis.
    vetoed_below_since: tuple = ()
    # ((pair, t), …): when each vetoed pair was vetoed (released after veto_max_s at most).
    vetoed_at: tuple = ()
    # ((pair, n), …): how often each pair was vetoed since the last primitive was done; its
    # hold lasts veto_max_s · 2^(n-1) at most.
    veto_counts: tuple = ()
    retarget: bool = False
    reason: str = ""
    # Times (s) of the vetoes within the last confirm_window_s, and until when armed pairs
    # wait for a confirm after confirm_after_vetoes of them (escalation; -inf: not now).
    veto_times_s: tuple = ()
    confirm_until_s: float = -math.inf
    # When the last primitive was done (s): no pair starts to dwell for settle_s after it.
    done_at_s: float = -math.inf
    # When the pair now armed armed (s): waiting for a confirm it stays shown confirm_hold_s.
    armed_at_s: float = -math.inf
    # Whether the confirm button has been down since the armed pair armed without a release:
    # a press that began before it armed is not for it.
    confirm_held: bool = False


@dataclass(frozen=True)
class ModeInputs:
    t_s: float
    # (verb, target) -> probability.
    probabilities: dict
    confirm: bool = False
    veto: bool = False
    stop: bool = False
    # The planner's answer for the pair in PLANNING: None (not planned yet), True, False.
    plan_ok: bool | None = None
    plan_reason: str = ""
    # Execution status while EXECUTING: "running", "finished", "failed".
    execution: str = "running"
    execution_reason: str = ""
    # Whether the running stage may be replanned toward a new reach target.
    retargetable: bool = False
    # The active reach's target has moved since it was planned (a knock of the table): in a
    # retargetable stage the reach is replanned to where it is now.
    target_moved: bool = False
    # Pairs the world rules out now (used with ``allowable_only``).
    disallowed: frozenset = frozenset()
    # Armed pairs that cannot be planned yet and wait (a set-down before the gaze has met the
    # table): they stay armed instead of being refused and spent.
    waiting: frozenset = frozenset()
    # Spent pairs that are a new act now (the executor's ``renew_in_place``: the manipulation
    # just done, its target's next act another one done where the held object is): no longer
    # spent, they may fire while their probability stays high.
    renewed: frozenset = frozenset()


def _clean(probabilities: dict) -> dict:
    return {k: (0.0 if (p is None or not math.isfinite(p)) else float(p))
            for k, p in probabilities.items()}


def given_not(p: dict, vetoed) -> dict:
    """The probabilities given that the intent is none of ``vetoed``: those count as 0 and the
    rest are divided by 1 - their sum (unchanged when nothing else is left)."""
    if not vetoed:
        return p
    rest = 1.0 - sum(p.get(k, 0.0) for k in vetoed)
    if rest <= 1e-9:
        return {k: 0.0 for k in p}
    return {k: (0.0 if k in vetoed else min(1.0, v / rest)) for k, v in p.items()}


def needs_confirm(state: ModeState, t_s: float, config: ExecutorConfig) -> bool:
    """Whether an armed pair waits for the operator's confirm now: always in confirm mode,
    else while an escalation after repeated vetoes lasts."""
    return config.confirm_required or t_s < state.confirm_until_s


def _with_veto(state: ModeState, t_s: float, config: ExecutorConfig) -> ModeState:
    """``state`` with a veto at ``t_s`` counted (and the escalation to confirm started or
    prolonged when it is the n-th within the window)."""
    if config.confirm_after_vetoes <= 0:
        return state
    times = tuple(v for v in state.veto_times_s if t_s - v < config.confirm_window_s) + (t_s,)
    until = state.confirm_until_s
    if len(times) >= config.confirm_after_vetoes or t_s < until:
        until = t_s + config.confirm_window_s
    return replace(state, veto_times_s=times, confirm_until_s=until)


def _stamped(state: ModeState, vetoed, t_s: float) -> tuple:
    """``state.vetoed_at`` with the pairs of ``vetoed`` not in it yet vetoed at ``t_s``."""
    at = dict(state.vetoed_at)
    for k in vetoed:
        at.setdefault(k, t_s)
    return tuple(sorted(at.items()))


def _counted(state: ModeState, vetoed) -> tuple:
    """``state.veto_counts`` with one more veto of each pair in ``vetoed``."""
    counts = dict(state.veto_counts)
    for k in vetoed:
        counts[k] = counts.get(k, 0) + 1
    return tuple(sorted(counts.items()))


def _track_candidate(state: ModeState, p: dict, t: float, config: ExecutorConfig,
                     exclude=None) -> ModeState:
    """Updates the dwelling candidate and the spent and vetoed sets from the probabilities."""
    low = config.threshold - config.hysteresis
    # A vetoed pair is released once it has stayed below the band for veto_release_s, or
    # after veto_max_s however high it stays (then it may fire again at once: not spent).
    since = dict(state.vetoed_below_since)
    at = dict(state.vetoed_at)
    counts = dict(state.veto_counts)
    expired = {k for k in state.vetoed
               if t - at.get(k, t) >= config.veto_max_s * 2 ** (counts.get(k, 1) - 1) - 1e-9}
    spent = frozenset(k for k in state.spent if p.get(k, 0.0) >= low and k not in expired)
    vetoed, below = set(), {}
    for k in state.vetoed:
        if k in expired:
            continue  # "not that one" speaks for a while, not for ever
        if p.get(k, 0.0) >= low:
            vetoed.add(k)
        elif t - since.get(k, t) < config.veto_release_s - 1e-9:
            vetoed.add(k)
            below[k] = since.get(k, t)
    vetoed = frozenset(vetoed)
    if config.renormalise_after_veto:
        p = given_not(p, vetoed)
    candidate, since_s = state.candidate, state.candidate_since_s
    if candidate is not None and p.get(candidate, 0.0) < low:
        candidate = None
    eligible = {k: v for k, v in p.items()
                if v >= config.threshold and k not in spent and k != exclude}
    if eligible:
        best = max(eligible, key=eligible.get)
        if candidate is None or (best != candidate and eligible[best] > p.get(candidate, 0.0)):
            candidate, since_s = best, t
    return replace(state, candidate=candidate, candidate_since_s=since_s, spent=spent,
                   vetoed=vetoed, vetoed_below_since=tuple(sorted(below.items())),
                   vetoed_at=tuple(sorted((k, v) for k, v in at.items() if k in vetoed)))


def advance(state: ModeState, inputs: ModeInputs, config: ExecutorConfig) -> ModeState:
    """The next mode state. Pure: no side effects, the same answer for the same arguments."""
    p = _clean(inputs.probabilities)
    if config.allowable_only:
        p = given_not(p, inputs.disallowed)
    t = inputs.t_s
    mode = state.mode

    if mode in (Mode.PLANNING, Mode.EXECUTING) and (inputs.stop or inputs.veto):
        why = "stop" if inputs.stop else "veto"
        vetoed = state.vetoed | ({state.active} if inputs.veto and state.active else set())
        aborted = replace(state, mode=Mode.ABORTED, reason=f"{why} pressed", retarget=False,
                          candidate=None, vetoed=frozenset(vetoed),
                          vetoed_at=_stamped(state, vetoed, t),
                          veto_counts=_counted(state, {state.active} & vetoed
                                               if inputs.veto else ()))
        return _with_veto(aborted, t, config) if inputs.veto else aborted

    if mode == Mode.PLANNING:
        if inputs.plan_ok is None:
            return state
        if inputs.plan_ok:
            return replace(state, mode=Mode.EXECUTING, retarget=False, reason="")
        return replace(state, mode=Mode.IDLE, reason=inputs.plan_reason, retarget=False)

    if mode == Mode.EXECUTING:
        if inputs.execution == "finished":
            return replace(state, mode=Mode.DONE, reason=inputs.execution_reason, done_at_s=t,
                           veto_counts=())
        if inputs.execution == "failed":
            return replace(state, mode=Mode.ABORTED, reason=inputs.execution_reason)
        tracked = _track_candidate(state, p, t, config, exclude=state.active)
        if inputs.target_moved and inputs.retargetable and state.active is not None:
            return replace(tracked, mode=Mode.PLANNING, retarget=True,
                           reason=f"{state.active[1]} moved: replanned")
        new = tracked.candidate
        # In confirm mode nothing moves unconfirmed: no retarget (the operator is shown the
        # running pair, not the new one, and would have to veto and confirm instead).
        if (config.allow_retarget and not needs_confirm(state, t, config)
                and inputs.retargetable
                and new is not None
                and state.active is not None and state.active[0] == "reach" == new[0]
                and new != state.active
                and t - tracked.candidate_since_s >= config.dwell_s - 1e-9):
            return replace(tracked, mode=Mode.PLANNING, active=new, candidate=None,
                           spent=tracked.spent | {new}, retarget=True)
        return tracked

    if mode == Mode.ARMED:
        tracked = _track_candidate(state, p, t, config)
        if inputs.veto or inputs.stop:
            dropped = {state.candidate} if state.candidate else set()
            spent = tracked.spent | dropped
            vetoed = tracked.vetoed | (dropped if inputs.veto else set())
            idle = replace(tracked, mode=Mode.IDLE, candidate=None, spent=frozenset(spent),
                           vetoed=frozenset(vetoed), vetoed_at=_stamped(tracked, vetoed, t),
                           veto_counts=_counted(tracked, dropped if inputs.veto else ()),
                           reason="veto pressed" if inputs.veto else "stop pressed")
            return _with_veto(idle, t, config) if inputs.veto else idle
        if tracked.candidate != state.candidate:
            shown = (needs_confirm(state, t, config)
                     and t - state.armed_at_s < config.confirm_hold_s - 1e-9
                     and state.candidate not in tracked.vetoed)
            if not shown:
                return replace(tracked, mode=Mode.IDLE, confirm_held=False)
            # Still shown: the operator may not have answered yet.
            tracked = replace(tracked, candidate=state.candidate,
                              candidate_since_s=state.candidate_since_s)
        # A confirm counts from a press that begins while the pair is armed (shown): one
        # held from before is for what was shown before (a confirm meant for "manipulate
        # coffee_can" planned the "set down" armed 0.4 s after it at once).
        fresh = inputs.confirm and not state.confirm_held
        tracked = replace(tracked, confirm_held=state.confirm_held and inputs.confirm)
        if needs_confirm(state, t, config) and not fresh:
            return tracked
        if state.candidate in inputs.waiting:
            return tracked
        return replace(tracked, mode=Mode.PLANNING, active=state.candidate, candidate=None,
                       spent=tracked.spent | {state.candidate})

    # IDLE, DONE, ABORTED: wait for a pair to dwell above threshold (from settle_s after the
    # last primitive was done at the earliest).
    if inputs.renewed & state.spent:
        state = replace(state, spent=state.spent - inputs.renewed)
    tracked = _track_candidate(state, p, t, config)
    if inputs.stop:
        return replace(tracked, candidate=None)
    settled_s = state.done_at_s + config.settle_s
    if tracked.candidate is not None and tracked.candidate_since_s < settled_s:
        tracked = replace(tracked, candidate_since_s=settled_s)
    if (tracked.candidate is not None
            and t - tracked.candidate_since_s >= config.dwell_s - 1e-9):
        return replace(tracked, mode=Mode.ARMED, confirm_held=inputs.confirm, armed_at_s=t)
    return tracked
