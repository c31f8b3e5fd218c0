"""Which objects each activity uses, read from the activity YAML files themselves.

The activity files (``gaze_autonomy/human/activities/NAME.yaml``) are the one place an
activity's objects are written. The scene (a scenario names the activity it lays out) and the
features (the n objects that are indexed) need that list but may not import ``human`` (see
DESIGN.md, "Parts and which may use which"), so this module, beneath every part like
``errors`` and ``shipped_files``, reads just the ``name`` and ``objects`` keys. The full
schema and the script's replay stay in :mod:`gaze_autonomy.human.activity`, which finds the
folder here too.
"""

import functools
from dataclasses import dataclass
from pathlib import Path

import yaml

from gaze_autonomy.errors import ActivityError
from gaze_autonomy.shipped_files import shipped_names, shipped_yaml_path

ACTIVITIES_DIR = Path(__file__).resolve().parent / "human" / "activities"


@dataclass(frozen=True)
class ActivityObjects:
    """An activity's name and its objects in the file's order; ``source`` the YAML file."""

    name: str
    objects: tuple[str, ...]
    source: str


def activity_names() -> list[str]:
    """The activities shipped with the package."""
    return shipped_names(ACTIVITIES_DIR)


def activity_path(name_or_path: str | Path) -> Path:
    """The YAML file of a shipped activity name, or the given path if it is a YAML file."""
    return shipped_yaml_path(name_or_path, ACTIVITIES_DIR, "activity", ActivityError)


def activity_objects(name_or_path: str | Path) -> ActivityObjects:
    """The name and objects of a shipped activity or of an activity YAML file."""
    return _read(activity_path(name_or_path).resolve())


@functools.cache
def _read(path: Path) -> ActivityObjects:
    where = str(path)
    try:
        root = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        raise ActivityError(f"activity '{where}': not valid YAML: {e}") from None
    if not isinstance(root, dict):
        raise ActivityError(f"activity '{where}': expected a mapping with keys name, objects, ...")
    name, objects = root.get("name"), root.get("objects")
    if not isinstance(name, str) or not name:
        raise ActivityError(f"activity '{where}': name is missing or empty; give it a name")
    if not isinstance(objects, list) or not objects or not all(
        isinstance(o, str) and o for o in objects
    ):
        raise ActivityError(
            f"activity '{where}': objects must be a non-empty list of object names; "
            f"got {objects!r}"
        )
    return ActivityObjects(name, tuple(objects), where)


def shipped_activity_objects() -> dict[str, tuple[str, ...]]:
    """Every shipped activity's objects, by activity name."""
    return {name: activity_objects(name).objects for name in activity_names()}
