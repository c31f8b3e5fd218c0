"""The executor's configuration and the affordance table: YAML files with dataclass schemas.

``load_executor_config`` reads the triggering rules (threshold, dwell, hysteresis, confirm,
period); ``load_affordances`` the table of what may be done with what is held (the paper's
"Specificity" lookup: mug + held pitcher -> pour, ...). Both are checked on load: unknown keys
and mistyped values name the file, line and key; unknown object names, goal kinds and
subverbs name what is allowed.
"""

from dataclasses import dataclass, field
from pathlib import Path

from gaze_autonomy.errors import ConfigError, allowed
from gaze_autonomy.scene.catalogue import OBJECT_NAMES
from gaze_autonomy.scene.scenario import check_yaml_against_schema

CONFIG_DIR = Path(__file__).resolve().parent / "config"
DEFAULT_EXECUTOR_CONFIG = CONFIG_DIR / "executor.yaml"
DEFAULT_AFFORDANCES = CONFIG_DIR / "affordances.yaml"

MOVE_GOALS = ("spoon_into", "spout_over", "above_seat", "aim_at")
SUBVERBS = ("stir", "scoop", "drop", "pour", "spray", "open", "close", "unscrew", "lift",
            "insert", "screw")
WHEN = ("", "held_seated", "held_unseated", "loaded", "empty")


@dataclass
class ExecutorConfig:
    """When a recognised pair triggers a primitive (see config/executor.yaml)."""

    threshold: float = 0.6
    dwell_s: float = 0.25
    hysteresis: float = 0.15
    confirm_required: bool = False
    # Escalation to confirm: after this many vetoes within ``confirm_window_s`` (0: never),
    # armed pairs wait for the operator's confirm until ``confirm_window_s`` has passed
    # without a veto (the implicit interface asks "this one?" once it has been wrong twice).
    confirm_after_vetoes: int = 0
    confirm_window_s: float = 30.0
    # While an armed pair waits for the confirm it stays shown at least this long (s), through
    # dips of its probability and pairs passing it: the operator answers what is shown after
    # a reaction time (0.25-0.6 s), and a proposal gone before that is not answered.
    confirm_hold_s: float = 1.0
    period_s: float = 0.01
    allow_retarget: bool = True
    # After a veto the vetoed pair counts as 0 and the others are renormalised
    # (P(b | not a) = P(b) / (1 - P(a))) until it falls below threshold - hysteresis.
    renormalise_after_veto: bool = True
    # A vetoed pair stays vetoed until its probability has stayed below threshold - hysteresis
    # this long (s): a dip in a saccade does not release it.
    veto_release_s: float = 1.0
    # ... and at most this long (s), however high it stays: "not that one" speaks for a while.
    veto_max_s: float = 10.0
    # After a primitive is done no pair starts to dwell for this long (s): a recogniser's
    # window still holds the gaze that went with the primitive just done (0: at once).
    settle_s: float = 0.0
    # The recogniser's pairs conditioned on what the arm can do now (``allowable_only``): pairs
    # the world rules out (a reach with a full gripper; move, manipulate or set down with an
    # empty one; a pair not in the affordance table) count as 0 and the rest are divided by
    # 1 - their sum: P(b | allowable), the executor's knowledge of the world as a prior.
    allowable_only: bool = False
    # The probability of a manipulation of a target the held object is not at yet (the
    # spoon's bowl not in the mug, the pitcher's spout not over it) counts for its
    # precondition, the move of the held object there; the manipulation, never spent, can
    # fire once it is there.
    move_before_manipulate: bool = True
    # The probability of a manipulation the recipe has none of left for the held object
    # (its subverb hint 'none', or a target the hint does not name) counts for the held
    # object's one manipulation left, where exactly one target has one.
    manipulation_left: bool = True
    # ... and a target whose next act the held object's state rules out now (the loaded
    # spoon's scoop) counts as having none left, where several have one.
    left_by_state: bool = True
    # The probability of a move to where the held object already is for its next act there
    # (a spoon in the pitcher, its scoop next) counts for the act.
    manipulate_when_there: bool = True
    # The manipulation just done, spent, fires again when the recipe's next act on its target
    # is another one, done where the held object already is (the mug's stir after the drop).
    renew_in_place: bool = True
    max_tool_speed_m_s: float = 0.22
    # Share of Kinova's planning joint velocities (0.8727 rad/s) the planner may use, and a
    # cap on its joint accelerations (rad/s²; Kinova's set allows 9.5 on joints 5-7).
    joint_velocity_fraction: float = 0.35
    max_joint_acceleration_rad_s2: float = 2.0


@dataclass
class MoveRule:
    held: str = ""
    targets: list[str] = field(default_factory=list)
    goal: str = ""


@dataclass
class SubverbRule:
    name: str = ""
    when: str = ""


@dataclass
class ManipulateRule:
    held: str = ""
    targets: list[str] = field(default_factory=list)
    subverbs: list[SubverbRule] = field(default_factory=list)


@dataclass
class AffordanceTable:
    """What may be done with a held object: move goals and manipulate subverbs per target."""

    move: list[MoveRule] = field(default_factory=list)
    manipulate: list[ManipulateRule] = field(default_factory=list)

    def move_goal(self, held: str, target: str) -> str | None:
        """The move goal kind for carrying ``held`` to ``target``, or None if not allowed."""
        for rule in self.move:
            if rule.held == held and target in rule.targets:
                return rule.goal
        return None

    def subverbs(self, held: str, target: str) -> list[SubverbRule]:
        """The manipulate subverbs allowed for ``held`` on ``target`` (empty: none)."""
        for rule in self.manipulate:
            if rule.held == held and target in rule.targets:
                return list(rule.subverbs)
        return []

    def refusal(self, verb: str, target: str, held: str, table: str = "table") -> str:
        """Why (verb, target) cannot be done with ``held`` in the gripper ('' none: it can),
        by what is held and this table alone (the planner checks the rest: reachability,
        collisions). ``table``: the support surface's name."""
        if verb == "reach":
            if held:
                return f"reach {target}: the gripper already holds '{held}'"
            if target == table:
                return "reach table: the table cannot be grasped"
            return ""
        if not held:
            return f"{verb} {target}: nothing is held"
        if target == held:
            return f"{verb} {target}: that is the held object"
        if verb == "set_down":
            return "" if target == table else (
                f"set_down {target}: objects are set down on the table only")
        if verb == "move" and self.move_goal(held, target) is None:
            return f"move {held} to {target}: not in the affordance table"
        if verb == "manipulate" and not self.subverbs(held, target):
            return f"manipulate {target} with {held}: not in the affordance table"
        return ""

    def disallowed(self, pairs, held: str, table: str = "table") -> frozenset:
        """The (verb, target) pairs among ``pairs`` that :meth:`refusal` rules out."""
        return frozenset(k for k in pairs if self.refusal(k[0], k[1], held, table))


def _load_typed(path: Path, schema: type, kind: str):
    from pydrake.common.yaml import yaml_load_typed

    from gaze_autonomy.shipped_files import read_config_text

    text = read_config_text(path, kind)
    check_yaml_against_schema(text, schema, source=str(path), kind=kind)
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=schema())
    except (RuntimeError, ValueError) as e:
        raise ConfigError(f"{kind} '{path}': {e}") from None


def load_executor_config(path: str | Path = DEFAULT_EXECUTOR_CONFIG) -> ExecutorConfig:
    """Loads and checks an executor config (defaults: config/executor.yaml)."""
    config = _load_typed(Path(path), ExecutorConfig, "executor config")
    validate_executor_config(config, str(path))
    return config


def validate_executor_config(config: ExecutorConfig, source: str = "<config>") -> None:
    def fail(key, message):
        raise ConfigError(f"executor config '{source}': {key} {message}")

    if not 0.0 < config.threshold <= 1.0:
        fail("threshold", f"is {config.threshold}; expected in (0, 1]")
    if not 0.0 <= config.hysteresis < config.threshold:
        fail("hysteresis", f"is {config.hysteresis}; expected in [0, threshold)")
    if not isinstance(config.confirm_after_vetoes, int) or config.confirm_after_vetoes < 0:
        fail("confirm_after_vetoes", f"is {config.confirm_after_vetoes!r}; expected an integer "
             ">= 0 (0: never)")
    for key in ("dwell_s", "veto_release_s", "veto_max_s", "confirm_window_s", "settle_s",
                "confirm_hold_s"):
        if getattr(config, key) < 0:
            fail(key, f"is {getattr(config, key)}; expected >= 0")
    if not 0.0 < config.joint_velocity_fraction <= 1.0:
        fail("joint_velocity_fraction", f"is {config.joint_velocity_fraction}; expected in (0, 1]")
    for key in ("period_s", "max_tool_speed_m_s", "max_joint_acceleration_rad_s2"):
        if getattr(config, key) <= 0:
            fail(key, f"is {getattr(config, key)}; expected > 0")


def load_affordances(path: str | Path = DEFAULT_AFFORDANCES) -> AffordanceTable:
    """Loads and checks an affordance table (default: config/affordances.yaml)."""
    table = _load_typed(Path(path), AffordanceTable, "affordance table")
    source = f"affordance table '{path}'"

    def check_objects(key, rule):
        for name_key, name in [(f"{key}.held", rule.held)] + [
                (f"{key}.targets[{j}]", t) for j, t in enumerate(rule.targets)]:
            if name not in OBJECT_NAMES:
                raise ConfigError(f"{source}: {name_key} '{name}' is not a known object; "
                                  f"known: {allowed(OBJECT_NAMES)}")

    for i, rule in enumerate(table.move):
        check_objects(f"move[{i}]", rule)
        if rule.goal not in MOVE_GOALS:
            raise ConfigError(f"{source}: move[{i}].goal '{rule.goal}' is not a goal kind; "
                              f"allowed: {allowed(MOVE_GOALS)}")
    for i, rule in enumerate(table.manipulate):
        check_objects(f"manipulate[{i}]", rule)
        if not rule.subverbs:
            raise ConfigError(f"{source}: manipulate[{i}].subverbs is empty")
        for j, s in enumerate(rule.subverbs):
            if s.name not in SUBVERBS:
                raise ConfigError(f"{source}: manipulate[{i}].subverbs[{j}].name '{s.name}' is "
                                  f"not a subverb the executor can do; allowed: "
                                  f"{allowed(SUBVERBS)}")
            if s.when not in WHEN:
                raise ConfigError(f"{source}: manipulate[{i}].subverbs[{j}].when '{s.when}' "
                                  f"is not known; allowed: '', {allowed(w for w in WHEN if w)}")
    return table
