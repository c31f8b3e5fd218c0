"""The closed-loop run record: it survives JSON, and its counts follow its events."""

import json
import math

import pytest

from gaze_autonomy.errors import EvaluationError
from gaze_autonomy.loop.records import LoopEvent, LoopRun


def _run():
    return LoopRun("powdered_drink", 3, "recogniser", faults=("noise",), completed=True,
                   time_s=120.5, n_primitives=21, primitives_done=21, idle_s=30.0, events=[
                       LoopEvent(1.0, "intent_onset", "reach", "spoon"),
                       LoopEvent(1.8, "trigger", "reach", "spoon", correct=True, latency_ms=800.0),
                       LoopEvent(9.0, "trigger", "reach", "mug", correct=False, latency_ms=10.0),
                       LoopEvent(40.0, "trigger", "reach", "mug", correct=False, during_idle=True),
                       LoopEvent(9.3, "veto"),
                   ])


def test_a_run_survives_json_and_counts_its_events():
    run = _run()
    d = json.loads(json.dumps(run.to_json()))
    assert d["wrong_triggers"] == 1 and d["false_triggers_idle"] == 1 and d["vetoes"] == 1
    assert math.isnan(d["wall_time_s"] or math.nan)
    back = LoopRun.from_json(d)
    assert back.events == run.events and back.faults == ("noise",) and back.time_s == 120.5


def test_unknown_trigger_fault_or_event_kind_is_refused_by_name():
    with pytest.raises(EvaluationError, match="trigger 'gaze'.*dwell, intent, recogniser"):
        LoopRun("x", 0, "gaze")
    with pytest.raises(EvaluationError, match="faults"):
        LoopRun("x", 0, "dwell", faults=("wind",))
    with pytest.raises(EvaluationError, match="kind 'boom'"):
        LoopEvent(0.0, "boom")
    with pytest.raises(EvaluationError, match="missing field 'seed'"):
        LoopRun.from_json({"scenario": "x", "events": []})


def test_the_event_log_marks_the_refused_trigger():
    from gaze_autonomy.loop.run import EventLog

    log = EventLog.__new__(EventLog)  # only its event list is used here
    log.events = [LoopEvent(1.0, "trigger", "reach", "mug", correct=False),
                  LoopEvent(1.2, "intent_onset", "reach", "spoon")]
    log._mark_trigger_refused("reach", "spoon")  # not the last trigger's pair: unchanged
    assert log.events[0].outcome == ""
    log._mark_trigger_refused("reach", "mug")
    assert log.events[0].outcome == "refused" and log.events[1].kind == "intent_onset"


def test_the_activity_is_matched_in_order_with_each_manipulations_subverb():
    """A run's primitives are the executor's records done with their post-condition met, in
    the script's order; a manipulation counts with its subverb: a lid lifted off by a move and
    then a scoop of the coffee can is not its opening (the scoop had counted as the open)."""
    from gaze_autonomy.autonomy.executor import PrimitiveRecord
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.loop.run import matched_primitives

    script = [Primitive(verb="reach", target="coffee_can_lid"),
              Primitive(verb="manipulate", target="coffee_can", held="coffee_can_lid",
                        subverb="open"),
              Primitive(verb="set_down", target="table", held="coffee_can_lid"),
              Primitive(verb="reach", target="spoon")]

    def done(verb, target, subverb="", met=True, outcome="done"):
        return PrimitiveRecord(verb, target, subverb, "", outcome, met, "")

    lifted = [done("reach", "coffee_can_lid"), done("move", "coffee_can"),
              done("set_down", "table"), done("reach", "spoon"),
              done("manipulate", "coffee_can", "scoop")]
    assert matched_primitives(script, lifted) == 1
    opened = [done("reach", "coffee_can_lid"), done("manipulate", "coffee_can", "close",
                                                     outcome="aborted"),
              done("manipulate", "coffee_can", "open"), done("set_down", "table", met=False),
              done("set_down", "table"), done("reach", "spoon")]
    assert matched_primitives(script, opened) == 4
    assert matched_primitives(script, opened[:4]) == 2
