"""The executor's mode machine on scripted probability streams (a pure function, no Drake)."""

import math
from dataclasses import replace

from gaze_autonomy.autonomy.config import ExecutorConfig
from gaze_autonomy.autonomy.modes import Mode, ModeInputs, ModeState, advance

CONFIG = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, period_s=0.01)
DT = 0.01
REACH_SPOON = ("reach", "spoon")
REACH_MUG = ("reach", "mug")


def run(stream, config=CONFIG, state=None, **fixed):
    """Feeds ``stream`` (a list of (t, probabilities, extra-input dict)) through the machine;
    returns the list of states after each step."""
    state = state or ModeState()
    states = []
    for t, probabilities, extra in stream:
        inputs = {**fixed, **extra}
        state = advance(state, ModeInputs(t_s=t, probabilities=probabilities, **inputs), config)
        states.append(state)
    return states


def steady(pair, p, t0, t1, **extra):
    n = int(round((t1 - t0) / DT))
    return [(t0 + k * DT, {pair: p}, extra) for k in range(n)]


def modes(states):
    return [s.mode for s in states]


def test_a_pair_above_threshold_arms_only_after_the_dwell():
    states = run(steady(REACH_SPOON, 0.9, 0.0, 0.3))
    first_armed = modes(states).index(Mode.ARMED)
    assert math.isclose(first_armed * DT, CONFIG.dwell_s, abs_tol=DT / 2)
    assert states[first_armed + 1].mode == Mode.PLANNING
    assert states[first_armed + 1].active == REACH_SPOON


def test_below_threshold_never_arms():
    assert Mode.ARMED not in modes(run(steady(REACH_SPOON, 0.59, 0.0, 1.0)))


def test_nan_probabilities_count_as_zero():
    stream = [(k * DT, {REACH_SPOON: math.nan}, {}) for k in range(100)]
    assert set(modes(run(stream))) == {Mode.IDLE}


def test_hysteresis_a_dip_above_the_lower_band_keeps_the_dwell_going():
    stream = (steady(REACH_SPOON, 0.9, 0.0, 0.1) + steady(REACH_SPOON, 0.5, 0.1, 0.15)
              + steady(REACH_SPOON, 0.9, 0.15, 0.3))
    states = run(stream)
    assert math.isclose(modes(states).index(Mode.ARMED) * DT, CONFIG.dwell_s, abs_tol=DT / 2)


def test_a_drop_below_the_lower_band_restarts_the_dwell():
    stream = (steady(REACH_SPOON, 0.9, 0.0, 0.1) + steady(REACH_SPOON, 0.4, 0.1, 0.15)
              + steady(REACH_SPOON, 0.9, 0.15, 0.5))
    states = run(stream)
    assert math.isclose(modes(states).index(Mode.ARMED) * DT, 0.15 + CONFIG.dwell_s,
                        abs_tol=DT / 2)


def test_a_steady_pair_fires_once_and_again_only_after_falling_below_the_band():
    plan_ok = {"plan_ok": True, "execution": "finished"}
    stream = steady(REACH_SPOON, 0.9, 0.0, 1.0, **plan_ok)
    fired = [s for s in run(stream) if s.mode == Mode.PLANNING]
    assert len(fired) == 1
    stream += steady(REACH_SPOON, 0.3, 1.0, 1.1, **plan_ok) + steady(REACH_SPOON, 0.9, 1.1, 2.0,
                                                                     **plan_ok)
    assert len([s for s in run(stream) if s.mode == Mode.PLANNING]) == 2


def test_confirm_required_waits_in_armed_until_confirm():
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, confirm_required=True)
    stream = steady(REACH_SPOON, 0.9, 0.0, 1.0)
    assert Mode.PLANNING not in modes(run(stream, config))
    assert modes(run(stream, config))[-1] == Mode.ARMED
    stream += [(1.0, {REACH_SPOON: 0.9}, {"confirm": True})]
    assert run(stream, config)[-1].mode == Mode.PLANNING


def test_a_pair_shown_for_the_confirm_stays_shown_for_the_hold_through_a_dip():
    """Cleaning sponge, recogniser with the confirm, operator seed 5: "move mug" armed for
    0.1 s at a time as its probability flickered round the threshold, and was never answered
    while the person wanted it for 31 s. Shown, a pair stays armed ``confirm_hold_s`` through
    a dip and a pair passing it, so a confirm after the reaction time plans it; after the
    hold the dip disarms it; a veto ends it at once; without the confirm the dip disarms."""
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, confirm_required=True,
                            confirm_hold_s=1.0)
    armed = steady(REACH_SPOON, 0.9, 0.0, 0.25)
    assert run(armed, config)[-1].mode == Mode.ARMED
    dip = armed + steady(REACH_SPOON, 0.2, 0.25, 0.5) + steady(REACH_MUG, 0.9, 0.5, 0.7)
    states = run(dip, config)
    assert all(s.mode == Mode.ARMED and s.candidate == REACH_SPOON for s in states[20:])
    confirmed = run(dip + [(0.7, {REACH_MUG: 0.9}, {"confirm": True})], config)[-1]
    assert confirmed.mode == Mode.PLANNING and confirmed.active == REACH_SPOON
    late = dip + steady(REACH_SPOON, 0.2, 0.7, 1.3)
    assert run(late, config)[-1].candidate != REACH_SPOON
    vetoed = run(dip[:30] + [(0.3, {REACH_SPOON: 0.2}, {"veto": True})], config)[-1]
    assert vetoed.mode == Mode.IDLE and REACH_SPOON in vetoed.vetoed
    no_hold = run(dip[:30], replace(config, confirm_hold_s=0.0))[-1]
    assert no_hold.mode == Mode.IDLE
    shipped = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15)  # no confirm
    assert run(armed + steady(REACH_SPOON, 0.2, 0.25, 0.3), shipped)[-1].mode != Mode.ARMED


def test_a_confirm_held_from_before_a_pair_armed_does_not_confirm_it():
    """Instant coffee, recogniser with confirm, seed 0: the operator's confirm for the
    "manipulate coffee_can" shown was still down when "set down" armed, and the set-down was
    planned at once (a wrong execution). A confirm counts from a press that begins while the
    pair is armed: held from before, it must be released and pressed again."""
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, confirm_required=True)
    SET_DOWN = ("set_down", "table")
    held = steady(SET_DOWN, 0.9, 0.0, 0.5, confirm=True)  # pressed before and as it arms
    states = run(held, config)
    assert Mode.ARMED in modes(states) and Mode.PLANNING not in modes(states)
    released = held + steady(SET_DOWN, 0.9, 0.5, 0.6)
    assert run(released, config)[-1].mode == Mode.ARMED
    again = released + [(0.6, {SET_DOWN: 0.9}, {"confirm": True})]
    last = run(again, config)[-1]
    assert last.mode == Mode.PLANNING and last.active == SET_DOWN
    # Without confirm mode a held confirm changes nothing: the pair fires after its dwell.
    assert Mode.PLANNING in modes(run(held, CONFIG))


def test_veto_while_armed_drops_the_pair_until_it_falls():
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, confirm_required=True)
    before = steady(REACH_SPOON, 0.9, 0.0, 0.5)
    stream = before + [(0.5, {REACH_SPOON: 0.9}, {"veto": True})]
    stream += steady(REACH_SPOON, 0.9, 0.51, 1.5)
    states = run(stream, config)
    assert states[len(before) - 1].mode == Mode.ARMED
    assert states[len(before)].mode == Mode.IDLE
    assert set(modes(states[len(before):])) == {Mode.IDLE}


def test_veto_or_stop_during_execution_aborts_at_once():
    for button in ("veto", "stop"):
        state = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON)
        (after,) = run([(1.0, {REACH_SPOON: 0.9}, {button: True})], state=state)
        assert after.mode == Mode.ABORTED
        assert button in after.reason


def test_a_refused_plan_returns_to_idle_with_its_reason():
    state = ModeState(mode=Mode.PLANNING, active=REACH_SPOON)
    (after,) = run([(1.0, {REACH_SPOON: 0.9}, {"plan_ok": False, "plan_reason": "no IK"})],
                   state=state)
    assert after.mode == Mode.IDLE and after.reason == "no IK"


def test_execution_failure_aborts_and_success_is_done():
    state = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON)
    (failed,) = run([(1.0, {}, {"execution": "failed", "execution_reason": "slipped"})],
                    state=state)
    (finished,) = run([(1.0, {}, {"execution": "finished"})], state=state)
    assert failed.mode == Mode.ABORTED and failed.reason == "slipped"
    assert finished.mode == Mode.DONE


def test_retarget_a_new_reach_target_replans_only_in_a_retargetable_stage():
    state = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON, spent=frozenset({REACH_SPOON}))
    stream = [(1.0 + k * DT, {REACH_SPOON: 0.2, REACH_MUG: 0.9}, {}) for k in range(40)]
    stuck = run(stream, state=state, retargetable=False)
    assert set(modes(stuck)) == {Mode.EXECUTING}
    moved = run(stream, state=state, retargetable=True)
    k = modes(moved).index(Mode.PLANNING)
    assert math.isclose(k * DT, CONFIG.dwell_s, abs_tol=DT / 2)
    assert moved[k].active == REACH_MUG and moved[k].retarget
    # In confirm mode nothing moves unconfirmed: no retarget (the loop's confirm battery had
    # a reach retargeted to the wrong object that the operator never confirmed).
    confirm = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, confirm_required=True)
    assert set(modes(run(stream, confirm, state=state, retargetable=True))) == {Mode.EXECUTING}


def test_no_retarget_to_a_different_verb():
    state = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON)
    stream = [(1.0 + k * DT, {("move", "mug"): 0.9}, {}) for k in range(40)]
    assert set(modes(run(stream, state=state, retargetable=True))) == {Mode.EXECUTING}


def test_the_machine_is_pure():
    state = ModeState()
    inputs = ModeInputs(t_s=0.0, probabilities={REACH_SPOON: 0.9})
    assert advance(state, inputs, CONFIG) == advance(state, inputs, CONFIG)
    assert state == ModeState()


def test_after_a_veto_the_next_most_likely_pair_fires():
    """A recogniser splitting two targets 0.53 / 0.47 (a lid on its pitcher) at threshold 0.5:
    the first fires, is vetoed while executing; the second, renormalised given 'not the
    first' (0.47 / 0.47), fires next. Without renormalisation nothing fires again."""
    config = ExecutorConfig(threshold=0.5, dwell_s=0.2, hysteresis=0.1, period_s=0.01)
    split = {REACH_MUG: 0.53, REACH_SPOON: 0.47}
    (state,) = run([(0.0, split, {})], config, state=ModeState(mode=Mode.EXECUTING,
                                                              active=REACH_MUG,
                                                              spent=frozenset({REACH_MUG})))
    assert state.mode == Mode.EXECUTING
    (aborted,) = run([(0.01, split, {"veto": True})], config, state=state)
    assert aborted.mode == Mode.ABORTED and aborted.vetoed == {REACH_MUG}
    stream = [(0.02 + k * DT, split, {}) for k in range(40)]
    states = run(stream, config, state=aborted)
    fired = [s for s in states if s.mode == Mode.PLANNING]
    assert fired and fired[0].active == REACH_SPOON
    plain = ExecutorConfig(threshold=0.5, dwell_s=0.2, hysteresis=0.1, period_s=0.01,
                           renormalise_after_veto=False)
    assert Mode.PLANNING not in modes(run(stream, plain, state=aborted))
    # The veto is forgotten once the vetoed pair has stayed below threshold - hysteresis for
    # veto_release_s (1 s); a shorter dip (a saccade away and back) keeps it.
    low = {REACH_MUG: 0.2, REACH_SPOON: 0.1}
    dip = run([(1.0 + k * DT, low, {}) for k in range(30)]
              + [(1.3 + k * DT, split, {}) for k in range(40)], config, state=aborted)
    assert all(s.vetoed == {REACH_MUG} for s in dip)
    assert REACH_MUG not in {s.active for s in dip if s.mode == Mode.PLANNING}
    later = run([(1.0 + k * DT, low, {}) for k in range(101)], config, state=aborted)
    assert later[-2].vetoed == {REACH_MUG} and later[-1].vetoed == frozenset()
    refire = run([(2.01 + k * DT, split, {}) for k in range(40)], config, state=later[-1])
    assert [s.active for s in refire if s.mode == Mode.PLANNING][:1] == [REACH_MUG]


def test_a_veto_while_armed_also_renormalises():
    config = ExecutorConfig(threshold=0.55, dwell_s=0.1, hysteresis=0.1, confirm_required=True)
    split = {REACH_MUG: 0.6, REACH_SPOON: 0.4}
    states = run([(k * DT, split, {}) for k in range(15)], config)
    assert states[-1].mode == Mode.ARMED and states[-1].candidate == REACH_MUG
    after = run([(0.15, split, {"veto": True})] + [(0.16 + k * DT, split, {}) for k in range(15)],
                config, state=states[-1])
    assert after[0].mode == Mode.IDLE and after[0].vetoed == {REACH_MUG}
    assert after[-1].mode == Mode.ARMED and after[-1].candidate == REACH_SPOON


def test_allowable_only_conditions_on_what_the_world_allows():
    """With nothing in the gripper a 'manipulate pitcher' reading (0.8) cannot be done: with
    ``allowable_only`` it counts as 0 and the reaches, renormalised (0.12 / 0.2 = 0.6 and
    0.4), decide; without it the impossible pair is the one that fires (for the planner to
    refuse) and the reach never does."""
    config = ExecutorConfig(threshold=0.5, dwell_s=0.1, hysteresis=0.1, allowable_only=True)
    manipulate = ("manipulate", "pitcher")
    p = {manipulate: 0.8, ("reach", "pitcher_lid"): 0.12, REACH_MUG: 0.08}
    stream = [(k * DT, p, {"disallowed": frozenset({manipulate})}) for k in range(20)]
    fired = [s for s in run(stream, config) if s.mode == Mode.PLANNING]
    assert fired and fired[0].active == ("reach", "pitcher_lid")
    plain = ExecutorConfig(threshold=0.5, dwell_s=0.1, hysteresis=0.1)
    fired_plain = [s.active for s in run(stream, plain) if s.mode == Mode.PLANNING]
    assert set(fired_plain) == {manipulate}
    # Nothing allowed at all: nothing fires (no division by zero).
    nothing = [(k * DT, p, {"disallowed": frozenset(p)}) for k in range(20)]
    assert set(modes(run(nothing, config))) == {Mode.IDLE}


def test_a_pair_that_cannot_be_planned_yet_waits_armed():
    """The intent trigger's set-down came 0.7 s after the pour, before the eyes met the table:
    refused ("no gaze point") and spent, it was lost. Waiting, it stays armed and is planned
    once it can be."""
    set_down = ("set_down", "table")
    waiting = run(steady(set_down, 1.0, 0.0, 0.6, waiting=frozenset({set_down})))
    assert Mode.PLANNING not in modes(waiting) and waiting[-1].mode == Mode.ARMED
    assert set_down not in waiting[-1].spent
    then = run(steady(set_down, 1.0, 0.6, 0.65), state=waiting[-1])
    assert then[0].mode == Mode.PLANNING and then[0].active == set_down


def test_two_vetoes_escalate_to_confirm_until_the_window_passes_without_one():
    """The implicit interface asks "this one?" once it has been wrong twice: after
    confirm_after_vetoes vetoes within confirm_window_s an armed pair waits for the confirm
    (no motion without it), and after a window without vetoes it fires at once again."""
    from gaze_autonomy.autonomy.modes import needs_confirm

    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15,
                            confirm_after_vetoes=2, confirm_window_s=5.0)
    state = ModeState()
    for k, t in enumerate((1.0, 3.0)):  # two wrong primitives, each vetoed while executing
        state = ModeState(mode=Mode.EXECUTING, active=REACH_MUG,
                          veto_times_s=state.veto_times_s, confirm_until_s=state.confirm_until_s)
        (state,) = run([(t, {REACH_MUG: 0.9}, {"veto": True})], config, state=state)
        assert state.mode == Mode.ABORTED
        assert needs_confirm(state, t + 0.01, config) == (k == 1)
    # Armed, the next pair now waits for the confirm...
    states = run(steady(REACH_SPOON, 0.9, 3.01, 4.0), config, state=state)
    assert Mode.ARMED in modes(states) and Mode.PLANNING not in modes(states)
    (confirmed,) = run([(4.0, {REACH_SPOON: 0.9}, {"confirm": True})], config, state=states[-1])
    assert confirmed.mode == Mode.PLANNING and confirmed.active == REACH_SPOON
    # ... and five seconds after the last veto a pair fires without one.
    later = ModeState(veto_times_s=state.veto_times_s, confirm_until_s=state.confirm_until_s)
    states = run(steady(("reach", "pitcher"), 0.9, 8.1, 8.5), config, state=later)
    assert Mode.PLANNING in modes(states)
    # One veto alone does not escalate; none at all with confirm_after_vetoes 0.
    (one,) = run([(1.0, {REACH_MUG: 0.9}, {"veto": True})], config,
                 state=ModeState(mode=Mode.EXECUTING, active=REACH_MUG))
    assert not needs_confirm(one, 1.01, config)
    (off,) = run([(1.0, {REACH_MUG: 0.9}, {"veto": True})], CONFIG, state=ModeState(
        mode=Mode.EXECUTING, active=REACH_MUG, veto_times_s=(0.5,)))
    assert not needs_confirm(off, 1.01, CONFIG)


def test_a_vetoed_pair_that_stays_high_is_released_after_veto_max_s():
    """A veto holds a pair off while it stays high, but not for ever: a veto of the intended
    reach by mistake locked it out for 300 s in closed loop while every other pair was fired
    and vetoed in turn. After veto_max_s it can fire again."""
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, veto_max_s=3.0)
    state = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON, spent=frozenset({REACH_SPOON}))
    (state,) = run([(1.0, {REACH_SPOON: 0.9}, {"veto": True})], config, state=state)
    assert REACH_SPOON in state.vetoed and REACH_SPOON in state.spent
    states = run(steady(REACH_SPOON, 0.9, 1.01, 3.9), config, state=state)
    assert Mode.PLANNING not in modes(states)  # held off while it stays high...
    states = run(steady(REACH_SPOON, 0.9, 3.9, 4.5), config, state=states[-1])
    fired = [s for s in states if s.mode == Mode.PLANNING]
    assert fired and fired[0].active == REACH_SPOON  # ... until 3 s after the veto
    assert REACH_SPOON not in states[-1].vetoed


def test_after_a_primitive_is_done_no_pair_dwells_until_settle_s_has_passed():
    """A pair high right after the end (the recogniser's window still holds the gaze that went
    with the primitive just done) starts its dwell only settle_s after the end; an abort
    (a veto) settles nothing."""
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, settle_s=1.0)
    executing = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON)
    (done,) = run([(5.0, {}, {"execution": "finished"})], config, executing)
    assert done.mode == Mode.DONE and done.done_at_s == 5.0
    states = run(steady(REACH_MUG, 0.9, 5.01, 7.0), config, done)
    armed_at = 5.01 + modes(states).index(Mode.ARMED) * DT
    assert math.isclose(armed_at, 5.0 + 1.0 + 0.2, abs_tol=DT / 2)
    # The same stream without the settle arms after the dwell alone.
    states = run(steady(REACH_MUG, 0.9, 5.01, 7.0), CONFIG, done)
    assert math.isclose(5.01 + modes(states).index(Mode.ARMED) * DT, 5.01 + 0.2, abs_tol=DT / 2)
    # Vetoed: the next pair may dwell at once.
    (aborted,) = run([(5.0, {}, {"veto": True})], config, executing)
    states = run(steady(REACH_MUG, 0.9, 5.01, 7.0), config, aborted)
    assert math.isclose(5.01 + modes(states).index(Mode.ARMED) * DT, 5.01 + 0.2, abs_tol=DT / 2)


def test_a_moved_reach_target_is_replanned_only_in_a_retargetable_stage():
    executing = ModeState(mode=Mode.EXECUTING, active=REACH_SPOON)
    (moved,) = run([(2.0, {REACH_SPOON: 0.9}, {"target_moved": True, "retargetable": True})],
                   state=executing)
    assert moved.mode == Mode.PLANNING and moved.active == REACH_SPOON and moved.retarget
    assert moved.reason == "spoon moved: replanned"
    (late,) = run([(2.0, {REACH_SPOON: 0.9}, {"target_moved": True, "retargetable": False})],
                  state=executing)
    assert late.mode == Mode.EXECUTING


def test_a_pair_vetoed_again_is_held_off_twice_as_long_until_a_primitive_is_done():
    """Closed loop, cleaning sponge: a wrong "reach spray_bottle" fired again each time its
    10 s hold ran out, six times. Vetoed a second time since the last primitive was done, a
    pair is held off for 2 · veto_max_s; a done primitive starts the count again."""
    config = ExecutorConfig(threshold=0.6, dwell_s=0.2, hysteresis=0.15, veto_max_s=3.0)
    state = ModeState(mode=Mode.EXECUTING, active=REACH_MUG, spent=frozenset({REACH_MUG}))
    (state,) = run([(1.0, {REACH_MUG: 0.9}, {"veto": True})], config, state=state)
    states = run(steady(REACH_MUG, 0.9, 1.01, 4.5), config, state=state)
    refired = next(s for s in states if s.mode == Mode.PLANNING)
    assert dict(refired.veto_counts) == {REACH_MUG: 1}
    (executing,) = run([(4.5, {REACH_MUG: 0.9}, {"plan_ok": True})], config, state=refired)
    (state,) = run([(5.0, {REACH_MUG: 0.9}, {"veto": True})], config, state=executing)
    assert dict(state.veto_counts) == {REACH_MUG: 2}
    states = run(steady(REACH_MUG, 0.9, 5.01, 10.9), config, state=state)
    assert Mode.PLANNING not in modes(states)  # 6 s, not 3
    states = run(steady(REACH_MUG, 0.9, 10.9, 11.5), config, state=states[-1])
    assert any(s.mode == Mode.PLANNING for s in states)
    (done,) = run([(12.0, {}, {"execution": "finished"})], config,
                  state=ModeState(mode=Mode.EXECUTING, active=REACH_SPOON,
                                  veto_counts=((REACH_MUG, 2),)))
    assert done.veto_counts == ()


def test_a_renewed_spent_pair_fires_again_while_it_stays_high():
    """The drop into the mug done, "manipulate mug" stays high for the stir: spent, it never
    fires again; renewed (the executor's word that the next act is another one, in place),
    it dwells and fires while it stays high, and only once."""
    stir = ("manipulate", "mug")
    executing = ModeState(mode=Mode.EXECUTING, active=stir, spent=frozenset({stir}))
    (done,) = run([(5.0, {stir: 0.9}, {"execution": "finished"})], CONFIG, executing)
    assert done.mode == Mode.DONE and stir in done.spent
    assert Mode.PLANNING not in modes(run(steady(stir, 0.9, 5.01, 7.0), CONFIG, done))
    states = run(steady(stir, 0.9, 5.01, 7.0, renewed=frozenset({stir})), CONFIG, done)
    fired = modes(states).index(Mode.PLANNING)
    assert math.isclose(5.01 + fired * DT, 5.01 + CONFIG.dwell_s + DT, abs_tol=DT / 2)
    # Planned, it is spent again; the renewal of a pair not spent changes nothing.
    assert stir in states[fired].spent
    idle = ModeState()
    assert run([(0.0, {stir: 0.9}, {"renewed": frozenset({stir})})])[0] == run(
        [(0.0, {stir: 0.9}, {})])[0] != idle
