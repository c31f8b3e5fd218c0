"""The run's EventLog on scripted system states: what it logs, and when (stand-in systems).

The log reads the executor and the safety monitor only when their state values changed (most
simulator steps are the gaze systems' 60 Hz events in between); these tests drive it step by
step and check that nothing is missed or logged twice.
"""

import math
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from gaze_autonomy.autonomy.modes import Mode
from gaze_autonomy.autonomy.safety import SafetyViolation, ViolationKind
from gaze_autonomy.loop.run import EventLog


@dataclass(frozen=True)
class _ExecutorValue:
    mode: Mode = Mode.IDLE
    primitive: str = ""
    grasp_command: int = -1
    records: tuple = ()


@dataclass(frozen=True)
class _MonitorValue:
    events: tuple = ()


@dataclass
class _World:
    """What the stand-ins read: replaced (never mutated) values, as the real systems do."""

    t_s: float = 0.0
    executor: _ExecutorValue = field(default_factory=_ExecutorValue)
    monitor: _MonitorValue = field(default_factory=_MonitorValue)
    held: int = -1


class _Port:
    def __init__(self, read):
        self.Eval = read


class _Stub:
    def __init__(self, world, ports, state=None):
        self._world, self._ports, self._state = world, ports, state

    def GetMyContextFromRoot(self, root):  # noqa: N802 (Drake's name)
        return root

    def GetOutputPort(self, name):  # noqa: N802
        return _Port(lambda ctx: self._ports[name](self._world))


class _Operator(_Stub):
    def state(self, ctx):
        out = SimpleNamespace(intent=np.full(8, -1.0), uv_px=np.zeros(2), confidence=1.0,
                              por_W=np.zeros(3), fixated_column=-1, saccade=False,
                              idle=False, buttons=np.zeros(3), done=False)
        return SimpleNamespace(k=0, out=out, intent_key=(), vetoes=0)


class _Executor(_Stub):
    def state(self, ctx):
        return self._world.executor


class _Monitor(_Stub):
    def monitor_state(self, ctx):
        return self._world.monitor


class _Root:
    def __init__(self, world):
        self._world = world

    def get_time(self):
        return self._world.t_s


def _log(world):
    executor = _Executor(world, {
        "mode": lambda w: [float(w.executor.mode.value)],
        "current_primitive": lambda w: w.executor.primitive,
        "records": lambda w: w.executor.records,
        "grasp_command": lambda w: [float(w.executor.grasp_command)],
    })
    parts = SimpleNamespace(
        operator=_Operator(world, {}), executor=executor,
        executor_config=SimpleNamespace(period_s=0.01),
        monitor=_Monitor(world, {"events": lambda w: w.monitor.events}),
        station=_Stub(world, {"grasp.state": lambda w: [float(w.held)]}),
        object_names=("mug", "spoon"), monitors=[])
    return EventLog(parts, 0.0)


def _steps(log, world, script):
    """Runs the log over ``script``: (t_s, change) pairs, change(world) or None."""
    root = _Root(world)
    for t_s, change in script:
        world.t_s = t_s
        if change is not None:
            change(world)
        log.observe(root)


def _kinds(log):
    return [(e.kind, e.t_s, e.target) for e in log.events]


def _grasp(world, command, held):
    world.executor = replace(world.executor, grasp_command=command)
    world.held = held


def test_a_grasp_let_go_while_commanded_to_hold_is_one_drop_at_its_step():
    world = _World()
    log = _log(world)
    _steps(log, world, [
        (0.01, lambda w: _grasp(w, 1, -1)),  # commanded to hold the spoon
        (0.02, lambda w: setattr(w, "held", 1)),  # the grasp takes hold
        (0.0205, None), (0.021, None),  # gaze events in between: nothing changes
        (0.03, lambda w: setattr(w, "held", -1)),  # it lets go, still commanded
        (0.0305, None), (0.04, None),
    ])
    assert _kinds(log) == [("drop", 0.03, "spoon")]


def test_a_commanded_release_is_no_drop():
    world = _World()
    log = _log(world)
    _steps(log, world, [
        (0.01, lambda w: _grasp(w, 0, 0)),
        (0.02, lambda w: _grasp(w, -1, 0)),  # release commanded
        (0.0205, None),
        (0.03, lambda w: setattr(w, "held", -1)),
    ])
    assert _kinds(log) == []


def test_each_safety_onset_and_executor_record_is_logged_once():
    world = _World()
    log = _log(world)
    violation = SafetyViolation(ViolationKind.TOOL_SPEED, 0.02, 0.3, 0.25, "tool at 300 mm/s")
    record = SimpleNamespace(t_end_s=0.03, verb="reach", target="mug", outcome="done",
                             post_condition_met=True, subverb="", detail="", ik_attempts=1)
    _steps(log, world, [
        (0.01, None),
        (0.02, lambda w: setattr(w, "monitor", _MonitorValue((violation,)))),
        (0.0205, None), (0.021, None),
        (0.03, lambda w: setattr(w, "executor", replace(w.executor, records=(record,)))),
        (0.0305, None),
        (0.04, lambda w: setattr(w, "monitor", _MonitorValue((violation,)))),  # same log
    ])
    assert _kinds(log) == [("safety_violation", 0.02, ""), ("primitive", 0.03, "mug")]
    assert log.events[0].detail == "tool_speed: tool at 300 mm/s"


def test_a_trigger_is_logged_at_the_executor_update_that_began_planning():
    world = _World()
    log = _log(world)
    planning = lambda w: setattr(w, "executor", replace(  # noqa: E731
        w.executor, mode=Mode.PLANNING, primitive="reach mug"))
    _steps(log, world, [(0.01, None), (0.0205, None), (0.03, planning), (0.0305, None),
                        (0.031, None)])
    (trigger,) = log.events
    assert (trigger.kind, trigger.verb, trigger.target) == ("trigger", "reach", "mug")
    assert math.isclose(trigger.t_s, 0.03) and trigger.correct is False
    assert log.status == [(0.03, "planning: reach mug")]
