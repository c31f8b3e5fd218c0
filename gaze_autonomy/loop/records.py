"""What one closed-loop run leaves behind: its spec, its events, its outcome.

The contract between the loop that runs (``loop/run.py``: one activity, one operator seed,
one trigger, some faults) and the battery that aggregates runs (``loop/battery.py``:
``loop.json``, the report). A run is judged here only on what it alone can say
(``completed``: every primitive done with its post-condition met, nothing dropped, no
safety violation); the battery adds the time bound (≤ 3× the intent-driven time of the same
scenario and seed), which needs the intent run.

Times are simulated seconds from the start of the run unless a name says otherwise.
"""

import json
import math
from dataclasses import asdict, dataclass, field

from gaze_autonomy.errors import EvaluationError, allowed

TRIGGERS = ("intent", "dwell", "recogniser")
# Run conditions besides the clean one: the five faults, and ``idle`` (the operator
# takes an idle period before every primitive: the Midas-touch test; loop/battery.py).
FAULTS = ("dropout", "noise", "offset", "latency", "nudge", "idle")
EVENT_KINDS = (
    "intent_onset",  # the operator starts intending primitive `index` (verb, target)
    "trigger",  # the executor armed a pair and started planning it (verb, target, correct;
    # outcome 'refused' when the plan was refused: no motion)
    "primitive",  # the executor reported a primitive (outcome, post_condition_met)
    "veto",  # the operator pressed veto
    "retarget",  # the executor replanned a reach to another target
    "replan",  # the executor replanned a reach to its own target, moved (the nudge)
    "ik_failure",  # a plan refused for an IK reason
    "safety_violation",  # the monitor counted a violation (detail: its kind)
    "drop",  # a held object left the gripper outside a release
    "idle_start",
    "idle_end",
    "fault",  # a fault was applied (detail: which; e.g. the nudge)
)


@dataclass(frozen=True)
class LoopEvent:
    t_s: float
    kind: str
    verb: str = ""
    target: str = ""
    # For `trigger`: does it match the operator's current intent (verb and target)?
    correct: bool | None = None
    # For `trigger`: ms from the intent's onset (or go time, see LoopRun.latency_reference).
    latency_ms: float | None = None
    # For `trigger`: fired while the operator was idle (a Midas-touch false trigger).
    during_idle: bool = False
    # For `primitive`: done / aborted / refused, and its post-condition.
    outcome: str = ""
    post_condition_met: bool | None = None
    # Free text: a refusal's reason, the violation's kind, the fault's name.
    detail: str = ""

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise EvaluationError(f"loop event kind {self.kind!r}: must be {allowed(EVENT_KINDS)}")


@dataclass
class LoopRun:
    """One closed-loop run."""

    scenario: str
    seed: int
    trigger: str
    faults: tuple[str, ...] = ()
    # Every primitive of the activity done with its post-condition met, no drop, no violation.
    completed: bool = False
    # Sim time at which the operator saw the activity done (or the run's end if never).
    time_s: float = math.nan
    n_primitives: int = 0  # primitives in the activity (the operator's dominant sequence)
    primitives_done: int = 0  # done with post-condition met
    idle_s: float = 0.0  # seconds of scheduled idle (no intent) in the run
    wall_time_s: float = math.nan
    model: str = ""  # the recogniser run folder (recogniser trigger), else ''
    latency_reference: str = "onset"  # what a trigger's latency_ms is measured from
    events: list[LoopEvent] = field(default_factory=list)

    def __post_init__(self):
        if self.trigger not in TRIGGERS:
            raise EvaluationError(f"loop run trigger {self.trigger!r}: must be {allowed(TRIGGERS)}")
        bad = [f for f in self.faults if f not in FAULTS]
        if bad:
            raise EvaluationError(f"loop run faults {bad}: each must be {allowed(FAULTS)}")
        self.faults = tuple(self.faults)

    def count(self, kind: str, **match) -> int:
        return sum(1 for e in self.events
                   if e.kind == kind and all(getattr(e, k) == v for k, v in match.items()))

    def executions(self) -> list:
        """The triggers that moved the arm: those whose plan was not refused."""
        return [e for e in self.events if e.kind == "trigger" and e.outcome != "refused"]

    @property
    def wrong_triggers(self) -> int:
        return sum(1 for e in self.executions() if e.correct is False and not e.during_idle)

    @property
    def false_triggers_idle(self) -> int:
        return sum(1 for e in self.executions() if e.during_idle)

    def to_json(self) -> dict:
        d = asdict(self)
        d["faults"] = list(self.faults)
        d["wrong_triggers"] = self.wrong_triggers
        d["false_triggers_idle"] = self.false_triggers_idle
        d["vetoes"] = self.count("veto")
        d["retargets"] = self.count("retarget")
        d["replans"] = self.count("replan")
        d["ik_failures"] = self.count("ik_failure")
        d["safety_violations"] = self.count("safety_violation")
        d["drops"] = self.count("drop")
        return json.loads(json.dumps(d, default=_json_default).replace("NaN", "null"))

    @classmethod
    def from_json(cls, d: dict, where: str = "loop run") -> "LoopRun":
        try:
            events = [LoopEvent(**e) for e in d["events"]]
            kwargs = {k: d[k] for k in (
                "scenario", "seed", "trigger", "faults", "completed", "time_s", "n_primitives",
                "primitives_done", "idle_s", "wall_time_s", "model", "latency_reference")}
        except KeyError as e:
            raise EvaluationError(f"{where}: missing field {e.args[0]!r}") from None
        except TypeError as e:
            raise EvaluationError(f"{where}: bad event ({e})") from None
        for k in ("time_s", "wall_time_s"):
            kwargs[k] = math.nan if kwargs[k] is None else float(kwargs[k])
        return cls(**kwargs, events=events)


def _json_default(value):
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
