"""The package's exceptions: one base class, one subclass per area.

Messages name the file (when there is one), the field, and what was allowed, e.g.
``scenario 'x.yaml': objects[2].name 'mugg' is not a known object; known: coffee_can, mug, ...``.
"""


class GazeAutonomyError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(GazeAutonomyError):
    """A YAML configuration (scenario, activity, training config) is malformed or names unknowns."""


class ModelError(GazeAutonomyError):
    """A robot/object model or a package:// URI cannot be found or is inconsistent."""


class SceneError(GazeAutonomyError):
    """The station cannot be built or operated as asked (unknown port, object, frame...)."""


class RecordingError(GazeAutonomyError):
    """A recording@1 folder, or a vendor file being imported, is malformed."""


class GazeError(GazeAutonomyError):
    """Gaze geometry was asked something it cannot answer (bad camera model, bad shapes)."""


class UsageError(GazeAutonomyError):
    """Command-line options that are out of range or do not go together."""


class OutputError(GazeAutonomyError):
    """An output file or folder cannot be written where asked (a folder or file in the way,
    no permission, a read-only file system)."""


class EvaluationError(GazeAutonomyError):
    """An evaluation was asked to score or run what it cannot (shapes, classes, folds, reports)."""


class ActivityError(ConfigError):
    """An activity description (the person's task script) is malformed."""


def allowed(names) -> str:
    """Formats a collection of valid names for an error message: 'a, b, c'."""
    return ", ".join(sorted(str(n) for n in names))


class RecognitionError(GazeAutonomyError):
    """A recogniser checkpoint, training run or prediction request is malformed or mismatched."""
