# The primitive executor's triggering rules (schema: gaze_autonomy/autonomy/config.py,
# ExecutorConfig). Probabilities are the recogniser's pair probabilities (or the product of
# its verb and target marginals).
# A pair arms when its probability stays >= threshold for dwell_s ...
# 0.5, from the held-out corpus subjects (s03, s10, loop input, models/recogniser_loop with its
# output calibrated to the training class frequencies, as the closed loop runs it;
# docs/studies/loop_trigger): the top pair is right in 74 % of the steps where it reaches 0.5
# (63 % of labelled steps get there), 78 % at 0.6 (53 %), 80 % at 0.7 (43 %). Replayed on the
# recogniser's output recorded in closed loop (other operators than the battery's), 0.5 with a
# 0.25 s dwell fires the intended pair for 89 % of the primitives, 0.6 / 0.5 s for 80 %.
threshold: 0.5
dwell_s: 0.25
# ... and a pair that has fired (or is armed) counts as gone only below threshold - hysteresis:
# a flicker around the threshold neither re-fires nor disarms it.
hysteresis: 0.15
# Whether an armed pair waits for the operator's confirm button before it is planned.
confirm_required: false
# Escalation to confirm: after this many vetoes within confirm_window_s (0: never), armed pairs
# wait for the operator's confirm (and no reach is retargeted) until confirm_window_s has passed
# without a veto: the implicit interface asks "this one?" once it has been wrong twice.
# docs/studies/loop_trigger/executor_escalate.yaml turns it on (2 vetoes, 30 s).
confirm_after_vetoes: 0
confirm_window_s: 30.0
# While an armed pair waits for the confirm it stays shown at least this long (s), through dips
# of its probability and pairs passing it: the operator answers what is shown after a reaction
# time (0.25-0.6 s). Withdrawn at the first dip, "move mug" was shown for 0.1 s at a time and
# never answered while the person wanted it for 31 s (cleaning sponge, recogniser with the
# confirm, operator seed 5, after the bottle's reach).
confirm_hold_s: 1.0
# The executor's periodic update (s): a veto or stop acts within one period.
period_s: 0.01
# A reach may be retargeted while it is still in its approach transit.
allow_retarget: true
# A veto says "not that one": while the vetoed pair's probability stays at or above
# threshold - hysteresis it counts as 0 and the other pairs are renormalised,
# P(b | not a) = P(b) / (1 - P(a)), so the next most likely pair can fire (two objects the
# recogniser splits 53 / 47, a lid on its pitcher, are then told apart by one veto).
renormalise_after_veto: true
# ... and a vetoed pair is released only once its probability has stayed below
# threshold - hysteresis this long (s). Released at the first dip, a vetoed "reach mug" fired
# again 0.5 s after each of 30 vetoes while the operator looked back at the spoon beside it
# (powdered drink, recogniser, seed 0, after an idle period).
veto_release_s: 1.0
# ... and at most this long (s), however high it stays: "not that one" speaks for a while. A
# veto of the intended "reach pitcher" (the operator's, 2.7 s into the reach; why it judged the
# reach wrong is not known yet) locked it out for 300 s while the operator kept looking at the
# pitcher, and the reaches of everything beside it were fired and vetoed in turn, 99 times
# (powdered drink, recogniser, seed 1). (That veto was the operator's mistake: the reach passed
# the mug on its way, since fixed in world_view.wrong_action.) Twice as long for each further
# veto of the same pair since the last primitive was done: a wrong "reach spray_bottle" fired
# again each time its hold ran out, six times (cleaning sponge, recogniser, seed 0).
veto_max_s: 10.0
# After a primitive is done no pair starts to dwell for this long (s): the recogniser's window
# (1.25 s) still holds the gaze that went with it. Replayed open loop, 1.25 s halves the wrong
# fires before the intended one (0.90 -> 0.56 a primitive) for 0.4 s more latency; in closed
# loop (one seed) it did not pay yet (docs/studies/loop_trigger, section 5). Off.
settle_s: 0.0
# Condition the pairs on what the gripper's content and the affordance table allow now
# (P(pair | allowable)). Off: replayed on closed-loop streams it fires the intended pair about
# as often, but it also turns the recogniser's spread-out output during idle gaze into
# confident allowable pairs (55 against 21 false fires a minute; docs/studies/loop_trigger).
allowable_only: false
# The probability of a manipulation of a target the held object is not at yet (the spoon's
# bowl not in the mug) counts for its precondition, the move there; the manipulation, never
# spent, fires once the object is there. The recogniser sees no arm motion, only the eyes
# on the target and the spoon in the hand, which in the corpus is the act on the target: in
# closed loop (instant coffee, seed 0) "manipulate mug" fired 30 times after the scoop and was
# refused each time while the intended "move mug" never fired.
move_before_manipulate: true
# The probability of a manipulation the recipe has none of left for the held object (its
# subverb hint is 'none' there: the pour done, the bottle's cap) counts for the held object's
# one manipulation left, where exactly one target has one (then, with move_before_manipulate,
# for the move there while it is not there yet). The recogniser names the act but not always
# its target: holding the spray bottle by the sponge it fired "manipulate mug" (pour done)
# and "manipulate spray_bottle_cap" 7 times, each refused, while the spray never fired
# (cleaning sponge, recogniser, nudge, seed 0, e33a0f7; 14 of 16). A hint that is not per
# target (a script's) leaves the pairs as they are.
manipulation_left: true
# Where several targets have a manipulation left, one whose next act the held object's state
# rules out now counts as having none: after the first scoop from the pitcher (the spoon
# loaded, the pitcher's second scoop and the mug's drop left) the recogniser said "manipulate
# pitcher" for 174 s while the person wanted the move to the mug, 27 proposals refused
# (powdered drink, confirm, seed 2, 32c252d). With left_by_state its probability counts for
# the drop into the mug, and (move_before_manipulate) for the move there.
left_by_state: true
# The other way from move_before_manipulate: the probability of a move to where the held object
# already is for its next act there (the spoon in the pitcher after the stir, the scoop next)
# counts for the act. The recogniser confuses the two (offline, 27 % of manipulate's steps are
# called move): in make demo at 1955e85 its "move pitcher" right after the stir was planned as
# a move, which lifts the spoon out first, and the person vetoed it as it cleared the rim.
manipulate_when_there: true
# A pair that fired stays spent until its probability falls below threshold - hysteresis, so a
# steady high probability triggers once. Two acts on one target in a row are one pair: after
# the second drop into the mug (instant coffee), "manipulate mug" stayed high for the stir and
# stayed spent, and the stir was never proposed in 50 s (confirm battery, seed 1, 67448bd;
# 12 of 17). With renew_in_place, the manipulation just done is no longer spent once the
# recipe's next act on its target is another one, done where the held object already is
# (the stir with the spoon in the mug, the pitcher's scoop after its stir); the same act again
# (the second drop, which needs a scoop first) stays spent.
renew_in_place: true
# The tool (gripper grasp frame) speed the planner keeps to: 250 mm/s is the bound near a
# person (ISO/TS 15066 reduced speed, which the safety monitor enforces on the measured
# motion); the plan keeps 30 mm/s below it for the arm's tracking overshoot.
max_tool_speed_m_s: 0.22
# Share of Kinova's planning joint velocities (0.8727 rad/s) the planner uses, and a cap on
# its joint accelerations (rad/s²). The station's controller has no acceleration feedforward
# and does not know the held object: it lags a command by about (kd·v + a)/kp = v/15 s +
# a/900 s² (kp 900, kd 60), and a held object sags the wrist further. The safety monitor's
# tracking bound is 0.05 rad. Measured: 0.052 rad on joint 7 in a twist at 0.6 and 9.5 rad/s²;
# 0.050 rad on joint 5 lifting the pitcher at 0.5 and 4 rad/s². At 0.35 and 2 rad/s² the
# motion's own lag is below 0.023 rad, the rest is left to the load.
joint_velocity_fraction: 0.35
max_joint_acceleration_rad_s2: 2.0
