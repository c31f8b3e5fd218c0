"""Activity scripts: what the simulated person does, loaded from YAML and checked on load.

An activity (the paper's Table 1) names its scenario (the workspace layout and head pose),
its objects, and its ordered actions. Each action is a list of steps; a step gives at most one
action primitive per hand role (``dominant``, ``other``), which start together and must both
finish before the next step (a barrier: the bimanual overlaps of the paper, e.g. the other
hand holds the mug while the dominant hand pours). Which physical hand plays which role is
the subject's business (handedness, see ``subjects.py``).

A primitive is ``verb`` ∈ {reach, move, set_down, manipulate}, ``target`` (an activity object
or the support surface ``table``), ``held`` (the object in the hand, empty for a reach) and,
for manipulate, ``subverb`` ∈ SUBVERBS. Loading replays the script hand by hand, so a
``move`` of an object the hand does not hold, or a reach with a full hand, is an error naming
the file, the line, the key and the allowed values (:class:`ActivityError`).

Shipped activities live in ``gaze_autonomy/human/activities/NAME.yaml``
(:data:`gaze_autonomy.activity_objects.ACTIVITIES_DIR`; that module reads their objects for
the parts beneath ``human``).
"""

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from gaze_autonomy.activity_objects import activity_path
from gaze_autonomy.errors import ActivityError, ConfigError, allowed
from gaze_autonomy.recording.labels import RELEASING_SUBVERBS
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.shipped_files import read_config_text, yaml_error_text

ROLES = ("dominant", "other")
SUBVERBS = (
    "open",
    "close",
    "stir",
    "scoop",
    "pour",
    "drop",
    "screw",
    "unscrew",
    "lift",
    "insert",
    "spray",
)
# Subverbs whose held object must be a container (it needs a `contents` frame to pour from).
CONTAINER_SUBVERBS = ("pour",)


@dataclass
class Primitive:
    """One hand's action primitive: verb, target, held object, manipulate subverb."""

    verb: str = ""
    target: str = ""
    held: str = ""
    subverb: str = ""
    # For a reach: the target's SDF frame the hand goes to ("grasp" or "grasp_<part>");
    # empty: whichever of the target's grasp frames is nearest the hand (people take the
    # handle on their side).
    frame: str = ""
    # Nominal duration (s) before the subject's speed factor; 0 picks the model's default.
    duration_s: float = 0.0


@dataclass
class Step:
    """Primitives that start together, at most one per role; the next step waits for both."""

    dominant: Primitive | None = None
    other: Primitive | None = None
    # Roles that open their hand at the step's start, leaving the object where it is.
    release: list[str] = field(default_factory=list)


@dataclass
class Action:
    """One action of Table 1 (e.g. "remove pitcher lid"): its steps in order."""

    name: str = ""
    steps: list[Step] = field(default_factory=list)


@dataclass
class Activity:
    """One activity script. ``source`` is the file it came from (for error messages)."""

    name: str = ""
    # Scenario providing the layout and the head pose: a shipped name or a path relative to
    # the activity file.
    scenario: str = ""
    objects: list[str] = field(default_factory=list)
    actions: list[Action] = field(default_factory=list)
    source: str = ""

    def steps(self) -> list[Step]:
        """All steps of all actions, in order."""
        return [step for action in self.actions for step in action.steps]

    def primitives(self, role: str) -> list[Primitive]:
        """The primitives one role performs, in order."""
        return [p for step in self.steps() if (p := getattr(step, role)) is not None]


def load_activity(name_or_path: str | Path) -> Activity:
    """Loads and validates an activity (a shipped name or a YAML path)."""
    path = activity_path(name_or_path)
    where = str(path)
    try:
        root = yaml.compose(read_config_text(path, "activity", ActivityError))
    except yaml.YAMLError as e:
        raise ActivityError(
            f"activity '{where}': malformed YAML at {yaml_error_text(e)}; must be a YAML mapping"
        ) from None
    if root is None:
        raise ActivityError(
            f"activity '{where}': the file is empty; must be a mapping with keys {_keys(Activity)}"
        )
    activity = _build(Activity, root, where, "")
    activity.source = where
    validate_activity(activity)
    return activity


def _fail(where: str, node, key: str, message: str):
    line = f" line {node.start_mark.line + 1}" if node is not None else ""
    raise ActivityError(f"activity '{where}'{line}: {key or '<top>'} {message}")


def _build(schema, node, where: str, key: str):
    """Builds ``schema`` (a dataclass, str, float, list[...] or X | None) from a YAML node."""
    origin = typing.get_origin(schema)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(schema) if a is not type(None)][0]
        if isinstance(node, yaml.ScalarNode) and node.tag.endswith(":null"):
            return None
        return _build(inner, node, where, key)
    if origin is list:
        if not isinstance(node, yaml.SequenceNode):
            _fail(where, node, key, "must be a list")
        (item,) = typing.get_args(schema)
        return [_build(item, n, where, f"{key}[{i}]") for i, n in enumerate(node.value)]
    if dataclasses.is_dataclass(schema):
        if not isinstance(node, yaml.MappingNode):
            _fail(where, node, key, f"must be a mapping with keys {_keys(schema)}")
        fields = {f.name: f for f in dataclasses.fields(schema) if f.name != "source"}
        hints = typing.get_type_hints(schema)
        values = {}
        for k_node, v_node in node.value:
            name = k_node.value
            sub = f"{key}.{name}" if key else name
            if name not in fields:
                _fail(where, k_node, sub, f"is not a known key; known: {_keys(schema)}")
            if name in values:
                _fail(where, k_node, sub, "appears twice; each key must appear once")
            values[name] = _build(hints[name], v_node, where, sub)
        return schema(**values)
    if not isinstance(node, yaml.ScalarNode):
        _fail(where, node, key, f"must be a single {schema.__name__}")
    if schema is float:
        try:
            return float(node.value)
        except ValueError:
            _fail(where, node, key, f"'{node.value}' is not a number; must be a number")
    return node.value


def _keys(schema) -> str:
    return allowed(f.name for f in dataclasses.fields(schema) if f.name != "source")


def grasp_frames(name: str) -> list[str]:
    """The grasp frames (``grasp``, ``grasp_<part>``) of a catalogue object."""
    from gaze_autonomy.scene.catalogue import object_spec

    return [n for n in object_spec(name).frames if n == "grasp" or n.startswith("grasp_")]


def scenario_file(activity: Activity) -> Path:
    """The YAML file of the activity's scenario: a shipped name, or a path (relative paths
    from the activity file's folder); ConfigError if there is none."""
    from gaze_autonomy.scene.scenario import scenario_path

    ref = Path(activity.scenario)
    if ref.suffix in (".yaml", ".yml") and not ref.is_absolute() and activity.source:
        ref = Path(activity.source).parent / ref
    return scenario_path(ref)


def validate_activity(activity: Activity) -> None:
    """Checks names against the catalogue and replays the hands; raises ActivityError."""
    from gaze_autonomy.scene.catalogue import OBJECT_NAMES, SUPPORT_SURFACE_NAME, object_spec

    where = activity.source or "<activity>"

    def fail(key: str, message: str):
        raise ActivityError(f"activity '{where}': {key} {message}")

    if not activity.name:
        fail("name", "is empty; give the activity a name")
    if not activity.scenario:
        fail("scenario", "is empty; name the scenario that lays out the workspace")
    try:
        scenario_file(activity)
    except ConfigError:
        from gaze_autonomy.scene.scenario import scenario_names

        fail(
            "scenario",
            f"'{activity.scenario}' is neither a shipped scenario nor a YAML file (relative"
            f" to the activity file); shipped: {allowed(scenario_names())}",
        )
    if not activity.objects:
        fail("objects", "is empty; must list the activity's objects")
    for i, name in enumerate(activity.objects):
        if name not in OBJECT_NAMES:
            fail(f"objects[{i}]", f"'{name}' is not a known object; known: {allowed(OBJECT_NAMES)}")
        if activity.objects.index(name) != i:
            fail(f"objects[{i}]", f"'{name}' appears twice; names must be unique")
    if not activity.actions:
        fail("actions", "is empty; must list at least one action")
    places = (*activity.objects, SUPPORT_SURFACE_NAME)
    held_by = {role: "" for role in ROLES}
    for a, action in enumerate(activity.actions):
        if not action.steps:
            fail(
                f"actions[{a}].steps",
                f"is empty (action '{action.name}'); must list at least one step",
            )
        for s, step in enumerate(action.steps):
            key = f"actions[{a}].steps[{s}]"
            for r, role in enumerate(step.release):
                if role not in ROLES:
                    fail(
                        f"{key}.release[{r}]", f"'{role}' is not a role; allowed: {allowed(ROLES)}"
                    )
                if not held_by[role]:
                    fail(f"{key}.release[{r}]", f"the {role} hand holds nothing to release")
                held_by[role] = ""
            if step.dominant is None and step.other is None and not step.release:
                fail(key, f"has no primitive and no release; give one of {allowed(ROLES)}")
            for role in ROLES:
                prim = getattr(step, role)
                if prim is None:
                    continue
                other = ROLES[1 - ROLES.index(role)]
                held_by[role] = _check_primitive(
                    prim,
                    f"{key}.{role}",
                    places,
                    held_by[role],
                    held_by[other],
                    fail,
                    object_spec,
                    SUPPORT_SURFACE_NAME,
                )
    for role in ROLES:
        if held_by[role]:
            fail(
                "actions",
                f"end with the {role} hand still holding '{held_by[role]}'; "
                "must set it down or release it",
            )


def _check_primitive(prim, key, places, holding, other_holding, fail, object_spec, surface):
    """Checks one primitive against the hand's state; returns what the hand holds after it."""
    if prim.verb not in VERBS:
        fail(f"{key}.verb", f"'{prim.verb}' is not a verb; allowed: {allowed(VERBS)}")
    if prim.target not in places:
        fail(
            f"{key}.target",
            f"'{prim.target}' is not an activity object or the support "
            f"surface; allowed: {allowed(places)}",
        )
    if prim.duration_s < 0:
        fail(f"{key}.duration_s", f"is {prim.duration_s}; expected >= 0 (0 = model default)")
    if prim.verb == "manipulate":
        if prim.subverb not in SUBVERBS:
            fail(
                f"{key}.subverb",
                f"'{prim.subverb}' is not a manipulate subverb; allowed: {allowed(SUBVERBS)}",
            )
    elif prim.subverb:
        fail(
            f"{key}.subverb",
            f"'{prim.subverb}' is given for verb '{prim.verb}'; only manipulate takes a subverb",
        )
    if prim.verb == "reach":
        if prim.held:
            fail(f"{key}.held", f"is '{prim.held}'; must be empty: a reach starts empty-handed")
        if holding:
            fail(key, f"reaches for '{prim.target}' while the hand still holds '{holding}'")
        if prim.target == surface:
            fail(f"{key}.target", "is the support surface; a reach must grasp an object")
        if prim.target == other_holding:
            fail(
                f"{key}.target",
                f"'{prim.target}' is held by the other hand; a reach must target a free object",
            )
        grasps = grasp_frames(prim.target)
        if prim.frame and prim.frame not in grasps:
            fail(
                f"{key}.frame",
                f"'{prim.frame}' is not a grasp frame of '{prim.target}'; "
                f"allowed: {allowed(grasps)}",
            )
        return prim.target
    if prim.frame:
        fail(f"{key}.frame", f"is given for verb '{prim.verb}'; only a reach takes a frame")
    if not prim.held:
        fail(
            f"{key}.held",
            f"is empty; a {prim.verb} needs the object in the hand (the hand holds '{holding}')"
            if holding
            else f"is empty; a {prim.verb} needs an object in the hand, and the hand holds nothing",
        )
    if prim.held != holding:
        fail(
            f"{key}.held",
            f"is '{prim.held}', but the hand holds {repr(holding) if holding else 'nothing'}",
        )
    if prim.target == prim.held:
        fail(f"{key}.target", f"is the held object '{prim.held}' itself; must be another place")
    if prim.verb == "set_down" and prim.target != surface:
        fail(f"{key}.target", f"'{prim.target}' is not a support; allowed: {surface}")
    if prim.subverb in CONTAINER_SUBVERBS and "contents" not in object_spec(prim.held).frames:
        fail(f"{key}.held", f"'{prim.held}' has no contents frame to {prim.subverb} from")
    if prim.verb == "set_down" or prim.subverb in RELEASING_SUBVERBS:
        return ""
    return holding
