"""What the recogniser's input holds: feature groups, window length, object slots.

The paper's per-step vector (Figure 2B) holds, for each of the n activity objects (indexed
Object 1 … n by gaze frequency) and the support surface, five values: the gaze object,
left-hand object and right-hand object one-hots, GOA and GOAS: 5 × (n + 1) = 25 for n = 4.
The output has fewer object slots than the input: the paper's 16 classes are 4 verbs ×
{Object 1, 2, 3, support surface}; "Object 4 was excluded from the model output since its
usage accounted for <1 % of the entire dataset". So two numbers, not one:

- ``n_feature_objects`` (default 4, the n of all three of the paper's activities): input
  slots. An activity with more objects keeps its n_feature_objects most-looked-at ones in the
  features; one with fewer fills the empty slots with "absent" (one-hots 0, GOA π, GOAS 0).
  Fixing it in the config, not taking it from each activity, is what lets one network be
  tested across activities (the paper's inter-activity results) and on new activity files.
- ``n_target_slots`` (default 3): output slots; a step whose target is Object k > 3 carries
  no class and is left out of training and scoring, as the paper does.

Blocks of the per-step vector are feature-major: all GO one-hots (slots Object 1 … n, then
the support surface), then the left-hand one-hots, the right-hand one-hots, GOA, GOAS — each
block only when its group is selected (HO selects both hand blocks).

``hands``: "both" (the paper's: each hand's object) or "dominant" (the other hand's block is
always empty). In the closed loop the robot's gripper is the operator's only acting hand and
fills the dominant hand's block, so a model trained with ``hands="dominant"`` sees in training
what it sees in the loop. A card written before this field existed has no ``hands`` key and
means "both"; ``to_json`` writes the key only for "dominant", so the keys of models and
evaluation folds trained with both hands are unchanged.

``gaze_cone_deg``: the gaze object's angular tolerance (``GazeConfig.cone_half_angle_deg``):
where the exact ray meets the support surface or nothing, an object within this cone of it is
the gaze object (0, the default, is the paper's definition: the exact ray). The paper's hit
test ran on scanned point clouds, more tolerant than an exact ray on exact meshes, and a
1–1.5° tracker bias puts the ray on the table behind thin and small objects
(docs/studies/recognition_gap, finding 4); a model trained with a cone must be run with the
same cone, so it is part of the input's definition and of the card. Like ``hands``, the key is
written only when it is not the default, so earlier cards and fold keys are unchanged.
"""

from dataclasses import asdict, dataclass, field

from gaze_autonomy.errors import ConfigError, allowed
from gaze_autonomy.features.indexing import WINDOW_STEPS

FEATURE_GROUPS = ("HO", "GO", "GOA", "GOAS")
# Channels of the per-step vector, in block order, and the group each belongs to.
CHANNELS = ("GO", "LHO", "RHO", "GOA", "GOAS")
CHANNEL_GROUP = {"GO": "GO", "LHO": "HO", "RHO": "HO", "GOA": "GOA", "GOAS": "GOAS"}
VERB_CLASSES = ("reach", "move", "set_down", "manipulate")
HAND_MODES = ("both", "dominant")


@dataclass(frozen=True)
class FeatureConfig:
    """The recogniser's input; stored in a model's card and checked against what is asked."""

    features: tuple[str, ...] = FEATURE_GROUPS
    # w: the window t_{i-w} … t_{i-1} (steps at the gaze rate; 75 = 1.25 s at 60 Hz).
    window_steps: int = WINDOW_STEPS
    # n: object slots of the input (Object 1 … n; the support surface has its own slot).
    n_feature_objects: int = 4
    # Object slots of the output classes (Object 1 … 3, then the support surface).
    n_target_slots: int = 3
    # A window whose steps are less than this share valid (gaze ray) carries no prediction.
    min_valid_fraction: float = 0.5
    # "both" hands' objects, or the "dominant" hand's alone (module docstring).
    hands: str = "both"
    # The gaze object's angular tolerance in degrees (module docstring); 0: the exact ray.
    gaze_cone_deg: float = 0.0
    channels: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if isinstance(self.features, list | tuple):
            object.__setattr__(self, "features", tuple(self.features))
        self.validate()
        object.__setattr__(
            self, "channels", tuple(c for c in CHANNELS if CHANNEL_GROUP[c] in self.features)
        )

    def validate(self) -> None:
        """Raises ConfigError naming the field and what is allowed."""
        features = self.features
        names = isinstance(features, tuple) and all(isinstance(f, str) for f in features)
        if (not names or not features or any(f not in FEATURE_GROUPS for f in features)
                or len(set(features)) != len(features)):
            shown = list(features) if isinstance(features, tuple) else features
            raise ConfigError(
                f"features {shown!r}: expected a non-empty set of "
                f"{allowed(FEATURE_GROUPS)} without repeats"
            )
        for key, low in (("window_steps", 1), ("n_feature_objects", 1), ("n_target_slots", 1)):
            value = getattr(self, key)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ConfigError(
                    f"feature config {key} is {value!r}; expected an integer >= {low}"
                )
        if self.n_target_slots > self.n_feature_objects:
            raise ConfigError(
                f"feature config n_target_slots ({self.n_target_slots}) exceeds "
                f"n_feature_objects ({self.n_feature_objects}); a target slot needs an input slot"
            )
        if self.hands not in HAND_MODES:
            raise ConfigError(
                f"feature config hands is {self.hands!r}; expected one of {allowed(HAND_MODES)}"
            )
        cone = self.gaze_cone_deg
        if (not isinstance(cone, int | float) or isinstance(cone, bool)
                or not 0.0 <= cone < 45.0):
            raise ConfigError(
                f"feature config gaze_cone_deg is {cone!r}; expected a number of degrees in [0, 45)"
            )
        fraction = self.min_valid_fraction
        if (not isinstance(fraction, int | float) or isinstance(fraction, bool)
                or not 0.0 < fraction <= 1.0):
            raise ConfigError(
                f"feature config min_valid_fraction is {fraction!r}; expected a number in (0, 1]"
            )

    @property
    def n_slots(self) -> int:
        """Columns per channel block: the object slots and the support surface."""
        return self.n_feature_objects + 1

    @property
    def n_features(self) -> int:
        """F, the length of the per-step vector."""
        return len(self.channels) * self.n_slots

    @property
    def target_names(self) -> tuple[str, ...]:
        """The target classes: object_1 … object_k, support_surface."""
        return tuple(f"object_{k + 1}" for k in range(self.n_target_slots)) + ("support_surface",)

    @property
    def class_names(self) -> tuple[str, ...]:
        """The verb × target pair classes, verb-major (the paper's eq. 3): 'reach:object_1' …"""
        return tuple(f"{v}:{t}" for v in VERB_CLASSES for t in self.target_names)

    def feature_names(self) -> tuple[str, ...]:
        """Names of the F features: 'GO:object_1', …, 'GOAS:support_surface'."""
        slots = [f"object_{k + 1}" for k in range(self.n_feature_objects)] + ["support_surface"]
        return tuple(f"{c}:{s}" for c in self.channels for s in slots)

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("channels")
        d["features"] = list(self.features)
        if self.hands == "both":
            d.pop("hands")  # the paper's, and every card's before the field (module docstring)
        if self.gaze_cone_deg == 0.0:
            d.pop("gaze_cone_deg")  # the paper's exact ray, and every card's before the field
        return d

    def gaze_config(self, base=None):
        """The gaze pipeline's config for this input: ``base`` (default ``GazeConfig()``) with
        this config's cone. A ``base`` with another non-zero cone is a ConfigError."""
        from dataclasses import replace

        from gaze_autonomy.gaze.gaze_table import GazeConfig

        base = base or GazeConfig()
        if base.cone_half_angle_deg not in (0.0, self.gaze_cone_deg):
            raise ConfigError(
                f"gaze config cone_half_angle_deg {base.cone_half_angle_deg} differs from the "
                f"feature config's gaze_cone_deg {self.gaze_cone_deg}: one cone for one input"
            )
        return replace(base, cone_half_angle_deg=float(self.gaze_cone_deg))

    @classmethod
    def from_json(cls, d: dict, where: str = "feature config") -> "FeatureConfig":
        known = {"features", "window_steps", "n_feature_objects", "n_target_slots",
                 "min_valid_fraction"}
        # Every key: a card written by this version has them all, and a missing one would
        # quietly become its default, a model read with other features than it was trained on.
        # The exceptions are ``hands``, absent exactly when "both", and ``gaze_cone_deg``,
        # absent exactly when 0 (module docstring).
        optional = {"hands", "gaze_cone_deg"}
        if not isinstance(d, dict) or not known <= set(d) <= known | optional:
            raise ConfigError(
                f"{where}: expected exactly the keys {allowed(known)} (and 'hands' for a "
                f"model of the dominant hand alone, 'gaze_cone_deg' for one with a gaze "
                f"cone); got {d!r}"
            )
        try:
            return cls(**d)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None


def parse_features(spec: str) -> tuple[str, ...]:
    """Feature groups from the command line: 'all' or e.g. 'HO,GOA,GOAS' (any order, any case)."""
    if spec.strip().lower() == "all":
        return FEATURE_GROUPS
    names = [s.strip().upper() for s in spec.replace("+", ",").split(",") if s.strip()]
    unknown = [n for n in names if n not in FEATURE_GROUPS]
    if unknown or not names:
        raise ConfigError(
            f"--features '{spec}': expected 'all' or a comma list of {allowed(FEATURE_GROUPS)}"
        )
    return tuple(g for g in FEATURE_GROUPS if g in names)
