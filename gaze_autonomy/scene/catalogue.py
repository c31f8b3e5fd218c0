"""The activity objects and the table: names, YCB-derived sizes and masses, frames, models.

One source of truth for the object models: the specs here hold every dimension the meshes
are built from (``ObjectSpec.dims_m``), the masses, and the named frames; the generator in
:mod:`gaze_autonomy.scene.object_models` turns them into the committed ``.obj``/``.sdf`` files
under ``models/sdf/objects/<name>/`` and ``models/sdf/table/``.

Object frame (every object): origin at the centre of the object's base (its bottom face),
z up, metres. Lids and caps have their frame at their own bottom; a container's
``lid_seat`` frame is where its lid's frame sits when the lid is closed.

Grasp frames (``grasp``, ``grasp_<part>``) follow the gripper convention: +z is the approach
direction (out of the gripper palm, into the object), +y the finger closing axis,
x = y × z. Region frames (``ObjectSpec.regions``) are points on the surface where people
fixate (handle, rim, inside...), with +z along the outward surface normal.
"""

import functools
import math
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from gaze_autonomy.errors import ModelError, allowed

SUPPORT_SURFACE_NAME = "table"

OBJECT_NAMES: tuple[str, ...] = (
    "pitcher",
    "pitcher_lid",
    "mug",
    "spoon",
    "coffee_can",
    "coffee_can_lid",
    "spray_bottle",
    "spray_bottle_cap",
    "sponge",
)

# Table (support surface): the model frame is at the centre of the top surface.
TABLE_TOP_SIZE_M: tuple[float, float, float] = (1.2, 0.8, 0.03)
TABLE_HEIGHT_M = 0.75
TABLE_LEG_SIZE_M = 0.05
TABLE_LEG_INSET_M = 0.05
TABLE_MASS_KG = 20.0

# Coulomb friction declared on every collision geometry (Drake proximity properties).
MU_DYNAMIC = 0.8
MU_STATIC = 1.0

_URI_ROOT = "package://gaze_autonomy/sdf"


@dataclass(frozen=True)
class FrameSpec:
    """A named frame fixed in an object: position (m) and SDF roll-pitch-yaw (rad)."""

    name: str
    xyz_m: tuple[float, float, float]
    rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class YcbReference:
    """The published figures of one YCB item, which one or more catalogue objects model.

    ``parts`` are the catalogue objects that together form the item as YCB measured it
    (a lid or cap placed on its container's ``lid_seat``). ``yaw_rad`` is the yaw about z
    of the YCB mesh's frame in our object frame: the YCB extents are the axis-aligned box
    of the scanned mesh, whose handle is not along an axis.
    """

    item: str
    mass_kg: float
    extents_m: tuple[float, float, float]
    parts: tuple[str, ...]
    yaw_rad: float = 0.0
    # Height of what the model adds on top of the YCB item (the coffee can lid's knob).
    added_height_m: float = 0.0


@dataclass(frozen=True)
class ObjectSpec:
    """Everything the generator, the station and the simulated person need about one object.

    ``extents_m`` is the axis-aligned size (x, y, z) of the model mesh in the object frame;
    ``dims_m`` the named dimensions the mesh is built from; ``frames`` the SDF frames on the
    link (``grasp``..., ``contents``, ``lid_seat``; ``com`` is added from the mesh);
    ``regions`` fixation points; ``fits_on`` the container a lid/cap closes.
    """

    name: str
    mass_kg: float
    extents_m: tuple[float, float, float]
    hollow: bool
    frames: dict[str, FrameSpec]
    regions: dict[str, FrameSpec] = field(default_factory=dict)
    dims_m: dict[str, float] = field(default_factory=dict)
    color_rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    fits_on: str | None = None
    ycb_item: str = ""


def rpy_from_axes(y_axis, z_axis) -> tuple[float, float, float]:
    """SDF/Drake roll-pitch-yaw (R = Rz·Ry·Rx) of the frame with the given y and z axes."""
    y = np.asarray(y_axis, dtype=float)
    z = np.asarray(z_axis, dtype=float)
    y = y / np.linalg.norm(y)
    z = z / np.linalg.norm(z)
    if abs(float(y @ z)) > 1e-9:
        raise ModelError(f"frame axes y={y.tolist()} and z={z.tolist()} are not orthogonal")
    R = np.column_stack([np.cross(y, z), y, z])
    cos_pitch = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cos_pitch)
    if cos_pitch < 1e-9:
        # Gimbal lock: only yaw - roll (or yaw + roll) is defined; put it all in yaw.
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    else:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    return tuple(_clean(v) for v in (roll, pitch, yaw))


def _clean(v: float) -> float:
    """Rounds away float noise (and -0.0) so the generated files are stable."""
    return round(float(v), 12) + 0.0


def _frame(name: str, xyz_m, y_axis, z_axis) -> FrameSpec:
    return FrameSpec(name, tuple(_clean(v) for v in xyz_m), rpy_from_axes(y_axis, z_axis))


def _region(name: str, xyz_m, normal) -> FrameSpec:
    """A fixation point with +z along the outward normal (y chosen horizontal where possible)."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, n)
    return _frame(name, xyz_m, y / np.linalg.norm(y), n)


def _point(name: str, xyz_m) -> FrameSpec:
    return FrameSpec(name, tuple(_clean(v) for v in xyz_m))


def _by_name(*frames: FrameSpec) -> dict[str, FrameSpec]:
    return {f.name: f for f in frames}


X, Y, Z = np.eye(3)

# --- The gripper the grasp frames are designed for (Robotiq 2F-85-like) -----------------------
# Sizes in the grasp frame G (as models/sdf/gripper_2f85 has them): pads 22 mm wide (x) and
# 40 mm long (z) centred on the pinch point, finger bars 20 mm thick (y) outside the pads and
# reaching 25 mm beyond the pinch point (+z), the housing's face 38 mm behind it.
GRIPPER_MAX_OPENING_M = 0.085
GRIPPER_PAD_WIDTH_M = 0.022
GRIPPER_PAD_LENGTH_M = 0.040
GRIPPER_FINGER_THICKNESS_M = 0.020
GRIPPER_FINGERTIP_BEYOND_PINCH_M = 0.025
GRIPPER_PALM_BEHIND_PINCH_M = 0.038
GRIPPER_PALM_HALF_SIZE_M = (0.025, 0.044)


def top_grasp_height(surface_z: float) -> float:
    """Pinch height of a top-down grasp whose fingertips stop 1 mm above a surface below.

    The fingers reach 25 mm past the pinch point, so a low part (a knob on a lid, a spoon
    handle, a sponge) is held by the pads' lower half with the pinch point above the part.
    """
    return surface_z + GRIPPER_FINGERTIP_BEYOND_PINCH_M + 0.001


# --- Containers with a handle: mug, pitcher ---------------------------------------------------
def _mug() -> ObjectSpec:
    d = dict(
        height=0.0813,
        outer_radius=0.0430,
        wall=0.0040,
        bottom=0.0060,
        bottom_chamfer=0.0020,
        handle_z_low=0.0170,
        handle_z_high=0.0660,
        handle_gap=0.0220,
        handle_width=0.0120,
        handle_thickness=0.0090,
        handle_corner_radius=0.0080,
    )
    R, H = d["outer_radius"], d["height"]
    x_bar = R + d["handle_gap"] + d["handle_thickness"] / 2
    z_mid = (d["handle_z_low"] + d["handle_z_high"]) / 2
    r_mid = R - d["wall"] / 2
    inner_mid = (d["bottom"] + H) / 2
    frames = _by_name(
        # Fingers close across the handle bar (along y); approach toward the mug axis.
        _frame("grasp", (x_bar, 0, z_mid), Y, -X),
        # Top-down pinch of the wall opposite the handle.
        _frame("grasp_rim", (-r_mid, 0, H - 0.010), -X, -Z),
        _point("contents", (0, 0, inner_mid)),
    )
    regions = _by_name(
        _region("handle", (x_bar + d["handle_thickness"] / 2, 0, z_mid), X),
        _region("rim", (-r_mid, 0, H), Z),
        _region("inside", (0, 0, d["bottom"]), Z),
        _region("inner_wall", (0, R - d["wall"], inner_mid), -Y),
        _region("outer_wall", (0, -R, H / 2), -Y),
    )
    return ObjectSpec(
        name="mug",
        mass_kg=0.118,
        extents_m=(R + x_bar + d["handle_thickness"] / 2, 2 * R, H),
        hollow=True,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.78, 0.12, 0.12, 1.0),
        ycb_item="025_mug",
    )


def _pitcher() -> ObjectSpec:
    d = dict(
        height=0.2424,
        outer_radius=0.0600,
        wall=0.0030,
        bottom=0.0040,
        bottom_chamfer=0.0030,
        handle_z_low=0.0500,
        handle_z_high=0.2150,
        handle_gap=0.0300,
        handle_width=0.0160,
        handle_thickness=0.0110,
        handle_corner_radius=0.0150,
        spout_reach=0.0908,
        spout_root_width=0.0300,
        spout_tip_width=0.0160,
        spout_drop=0.0060,
        spout_floor=0.0030,
        spout_side=0.0025,
        lid_plug_depth=0.0120,
    )
    R, H = d["outer_radius"], d["height"]
    x_bar = R + d["handle_gap"] + d["handle_thickness"] / 2
    z_mid = (d["handle_z_low"] + d["handle_z_high"]) / 2
    r_mid = R - d["wall"] / 2
    frames = _by_name(
        _frame("grasp", (x_bar, 0, z_mid), Y, -X),
        # Top-down pinch of the wall at +y (a quarter turn from handle and spout).
        _frame("grasp_rim", (0, r_mid, H - 0.010), Y, -Z),
        # Water level of a pitcher filled a third: where the spoon stirs and scoops.
        _point("contents", (0, 0, d["bottom"] + (H - d["bottom"]) / 3)),
        _point("lid_seat", (0, 0, H - d["lid_plug_depth"])),
    )
    regions = _by_name(
        _region("handle", (x_bar + d["handle_thickness"] / 2, 0, z_mid), X),
        _region("spout", (-d["spout_reach"] + 0.005, 0, H - d["spout_drop"] / 2), Z),
        _region("rim", (0, R - d["wall"] / 2, H), Z),
        _region("inside", (0, 0, d["bottom"]), Z),
        _region("inner_wall", (0, -(R - d["wall"]), H / 2), Y),
        _region("outer_wall", (0, -R, H / 2), -Y),
        # The paper's heat maps: people look at the top and the bottom of the pitcher.
        _region("top", (0, R, H - 0.02), Y),
        _region("bottom", (0, -R, 0.02), -Y),
    )
    return ObjectSpec(
        name="pitcher",
        mass_kg=0.178,
        extents_m=(d["spout_reach"] + x_bar + d["handle_thickness"] / 2, 2 * R, H),
        hollow=True,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.20, 0.40, 0.85, 0.9),
        ycb_item="019_pitcher_base",
    )


def _pitcher_lid() -> ObjectSpec:
    pitcher = _pitcher().dims_m
    mouth_radius = pitcher["outer_radius"] - pitcher["wall"]
    d = dict(
        # The plug fits the mouth with 0.5 mm radial clearance; the disc overhangs the rim.
        plug_radius=mouth_radius - 0.0005,
        plug_wall=0.0025,
        plug_depth=pitcher["lid_plug_depth"],
        disc_radius=pitcher["outer_radius"] + 0.0010,
        disc_thickness=0.0030,
        # The knob is tall enough for the pads to hold its cap with the fingertips above
        # the disc (see top_grasp_height).
        knob_stem_radius=0.0090,
        knob_stem_height=0.0140,
        knob_radius=0.0160,
        knob_height=0.0120,
    )
    disc_top = d["plug_depth"] + d["disc_thickness"]
    height = disc_top + d["knob_stem_height"] + d["knob_height"]
    frames = _by_name(
        _frame("grasp", (0, 0, top_grasp_height(disc_top)), Y, -Z),
    )
    regions = _by_name(
        _region("knob", (0, 0, height), Z),
        _region("top", (0, d["disc_radius"] / 2, disc_top), Z),
        _region("rim", (0, d["disc_radius"], disc_top - d["disc_thickness"] / 2), Y),
    )
    return ObjectSpec(
        name="pitcher_lid",
        mass_kg=0.050,
        extents_m=(2 * d["disc_radius"], 2 * d["disc_radius"], height),
        hollow=False,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.85, 0.85, 0.90, 1.0),
        fits_on="pitcher",
        ycb_item="019_pitcher_base (lid, unverified)",
    )


def _coffee_can() -> ObjectSpec:
    d = dict(
        height=0.1377,
        outer_radius=0.0486,
        wall=0.0025,
        bottom=0.0030,
        bottom_chamfer=0.0020,
        lid_skirt_depth=0.0100,
    )
    R, H = d["outer_radius"], d["height"]
    r_mid = R - d["wall"] / 2
    frames = _by_name(
        # The can (Ø97 mm) is wider than the gripper opens: grasp its rim from above.
        _frame("grasp", (0, r_mid, H - 0.010), Y, -Z),
        # The coffee powder fills the lower 40 % of the can.
        _point("contents", (0, 0, d["bottom"] + 0.4 * (H - d["bottom"]))),
        _point("lid_seat", (0, 0, H - d["lid_skirt_depth"])),
    )
    regions = _by_name(
        _region("rim", (0, R - d["wall"] / 2, H), Z),
        _region("inside", (0, 0, d["bottom"]), Z),
        _region("inner_wall", (0, -(R - d["wall"]), H / 2), Y),
        _region("label", (-R, 0, H / 2), -X),
        _region("outer_wall", (0, -R, H / 2), -Y),
    )
    return ObjectSpec(
        name="coffee_can",
        mass_kg=0.400,
        extents_m=(2 * R, 2 * R, H),
        hollow=True,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.10, 0.25, 0.60, 1.0),
        ycb_item="002_master_chef_can",
    )


def _coffee_can_lid() -> ObjectSpec:
    can = _coffee_can().dims_m
    d = dict(
        # The skirt slips over the can with 0.2 mm radial clearance.
        skirt_inner_radius=can["outer_radius"] + 0.0002,
        outer_radius=0.05115,
        skirt_depth=can["lid_skirt_depth"],
        top_thickness=0.0025,
        # Not on the YCB lid: a knob, because the lid (Ø102 mm) is wider than the gripper
        # opens and a seated lid's edge cannot be pinched.
        knob_stem_radius=0.0080,
        knob_stem_height=0.0140,
        knob_radius=0.0150,
        knob_height=0.0120,
    )
    top = d["skirt_depth"] + d["top_thickness"]
    height = top + d["knob_stem_height"] + d["knob_height"]
    frames = _by_name(
        _frame("grasp", (0, 0, top_grasp_height(top)), Y, -Z),
    )
    regions = _by_name(
        _region("knob", (0, 0, height), Z),
        _region("top", (0, d["outer_radius"] / 2, top), Z),
        _region("rim", (0, -d["outer_radius"], top / 2), -Y),
    )
    return ObjectSpec(
        name="coffee_can_lid",
        mass_kg=0.014,
        extents_m=(2 * d["outer_radius"], 2 * d["outer_radius"], height),
        hollow=False,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.15, 0.15, 0.15, 1.0),
        fits_on="coffee_can",
        ycb_item="002_master_chef_can (lid)",
    )


# The manipulations done where a move leaves the held object (a lid's or cap's insert and screw
# work on its seat instead): the planner checks the held object is there before one
# (autonomy.primitives), and the operator watches one worked there (human.world_view).
DONE_IN_PLACE = ("stir", "scoop", "drop", "pour", "spray")


# The spray: the arm tilts the upright bottle about the point this far up its axis from its
# base (m), and the operator, watching that point, sees the bottle kept at its aim or taken
# away (autonomy.primitives' spray, human.world_view's SPRAY_DRIFT_M).
SPRAY_PIVOT_HEIGHT_M = 0.10


def _spray_bottle() -> ObjectSpec:
    d = dict(
        # Rounded-rectangle body: half-depth along x (the nozzle side is +x), half-width y.
        half_depth=0.0300,
        half_width=0.0475,
        wall=0.0025,
        bottom=0.0030,
        shoulder_z=0.1650,
        neck_base_z=0.1970,
        neck_top_z=0.2100,
        neck_radius=0.0140,
        neck_wall=0.0025,
        cap_thread_depth=0.0120,
    )
    grasp_z = 0.100
    # Pinch across the 60 mm depth 25 mm in from the -y face, so the palm clears the body.
    grasp_y = -(d["half_width"] - 0.025)
    frames = _by_name(
        _frame("grasp", (0, grasp_y, grasp_z), X, Y),
        _point("contents", (0, 0, d["bottom"] + 0.5 * (d["shoulder_z"] - d["bottom"]))),
        _point("lid_seat", (0, 0, d["neck_top_z"] - d["cap_thread_depth"])),
    )
    regions = _by_name(
        _region("body", (d["half_depth"], 0, grasp_z), X),
        _region("label", (0, -d["half_width"], grasp_z), -Y),
        _region("neck", (0, -d["neck_radius"], (d["neck_base_z"] + d["neck_top_z"]) / 2), -Y),
        _region("inside", (0, 0, d["bottom"]), Z),
    )
    return ObjectSpec(
        name="spray_bottle",
        mass_kg=0.982,
        extents_m=(2 * d["half_depth"], 2 * d["half_width"], d["neck_top_z"]),
        hollow=True,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.30, 0.65, 0.95, 0.8),
        ycb_item="022_windex_bottle",
    )


def _spray_bottle_cap() -> ObjectSpec:
    bottle = _spray_bottle().dims_m
    d = dict(
        bore_radius=bottle["neck_radius"] + 0.0001,
        bore_depth=bottle["cap_thread_depth"],
        closure_radius=0.0170,
        closure_height=0.0220,
        # The sprayer head: a rounded block, a nozzle toward +x and a trigger below it.
        head_center_x=0.0050,
        head_half_depth=0.0200,
        head_half_width=0.0170,
        head_bottom_z=0.0200,
        height=0.0718,
        nozzle_reach=0.0509,
        nozzle_half_width=0.0070,
        nozzle_bottom_z=0.0500,
        trigger_x=0.0290,
        trigger_half_depth=0.0050,
        trigger_half_width=0.0080,
        trigger_bottom_z=0.0180,
        # The dip tube a trigger sprayer draws through (not in the mesh): lifting the head
        # off the bottle means drawing this much tube out first (the person's "lift";
        # inserting it back starts this high above the seat). The executor's lift raises the
        # head LIFT_OFF_M only (5 cm, issue 8: the simulated head has no tube), which the
        # operator, expecting the tube out, sees done only after its patience.
        dip_tube_length=0.12,
    )
    grasp_z = (d["head_bottom_z"] + d["height"]) / 2 - 0.004
    frames = _by_name(
        # From behind (the nozzle points away), fingers across the 34 mm wide head.
        _frame("grasp", (0, 0, grasp_z), Y, X),
    )
    regions = _by_name(
        _region("nozzle", (d["nozzle_reach"], 0, (d["nozzle_bottom_z"] + d["height"]) / 2), X),
        _region("trigger", (d["trigger_x"] + d["trigger_half_depth"], 0, 0.035), X),
        _region("head", (0, -d["head_half_width"], grasp_z), -Y),
        _region("closure", (0, -d["closure_radius"], d["bore_depth"] / 2), -Y),
    )
    return ObjectSpec(
        name="spray_bottle_cap",
        mass_kg=0.040,
        extents_m=(d["closure_radius"] + d["nozzle_reach"], 2 * d["head_half_width"], d["height"]),
        hollow=False,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.95, 0.95, 0.95, 1.0),
        fits_on="spray_bottle",
        ycb_item="022_windex_bottle (trigger sprayer)",
    )


def _spoon() -> ObjectSpec:
    d = dict(
        length=0.1957,
        bowl_half_length=0.0300,
        bowl_half_width=0.02075,
        bowl_depth=0.0120,
        bowl_thickness=0.0020,
        handle_thickness=0.0030,
        # The handle arches from the bowl rim up to its peak and down to the tip on the table.
        handle_peak_x=-0.0100,
        handle_wide_x=-0.0700,
        handle_width_root=0.0090,
        handle_width_peak=0.0100,
        handle_width_wide=0.0140,
        handle_width_tip=0.0120,
        height=0.0210,
    )
    half = d["length"] / 2
    grasp_x = d["handle_peak_x"]
    frames = _by_name(
        # Top-down, fingers across the handle where it arches highest above the table; the
        # pads' lower half holds it (the pinch point is above the spoon, see top_grasp_height).
        _frame("grasp", (grasp_x, 0, top_grasp_height(0.0)), Y, -Z),
    )
    bowl_x = half - d["bowl_half_length"]
    regions = _by_name(
        _region("bowl", (bowl_x, 0, d["bowl_thickness"]), Z),
        _region("bowl_back", (bowl_x, 0, 0.0), -Z),
        _region("handle", (grasp_x, 0, d["height"]), Z),
        _region("tip", (-half + 0.005, 0, d["handle_thickness"]), Z),
    )
    return ObjectSpec(
        name="spoon",
        mass_kg=0.030,
        extents_m=(d["length"], 2 * d["bowl_half_width"], d["height"]),
        hollow=False,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.75, 0.75, 0.78, 1.0),
        ycb_item="031_spoon",
    )


def _sponge() -> ObjectSpec:
    d = dict(length=0.1112, width=0.0791, height=0.0190, scrub_thickness=0.0040)
    frames = _by_name(
        # Top-down across the 79 mm width (the gripper opens 85 mm), fingertips above the table.
        _frame("grasp", (0, 0, top_grasp_height(0.0)), Y, -Z),
    )
    regions = _by_name(
        _region("scrubber", (0, 0, d["height"]), Z),
        _region("sponge", (0, -d["width"] / 2, (d["height"] - d["scrub_thickness"]) / 2), -Y),
        _region("end", (d["length"] / 2, 0, d["height"] / 2), X),
    )
    return ObjectSpec(
        name="sponge",
        mass_kg=0.0062,
        extents_m=(d["length"], d["width"], d["height"]),
        hollow=False,
        frames=frames,
        regions=regions,
        dims_m=d,
        color_rgba=(0.95, 0.85, 0.20, 1.0),
        ycb_item="026_sponge",
    )


_SPECS: MappingProxyType = MappingProxyType(
    {
        spec.name: spec
        for spec in (
            _pitcher(),
            _pitcher_lid(),
            _mug(),
            _spoon(),
            _coffee_can(),
            _coffee_can_lid(),
            _spray_bottle(),
            _spray_bottle_cap(),
            _sponge(),
        )
    }
)

# Published YCB figures (FACTS.md) the models are checked against. The mug's and pitcher's
# yaws (37.7°, 43.8°) were solved, with their body radius / spout reach, so that one turn of
# our mesh reproduces both horizontal YCB extents (models/sdf/objects/README.md).
YCB_ITEMS: dict[str, YcbReference] = {
    "025_mug": YcbReference("025_mug", 0.118, (0.1053, 0.0930, 0.0813), ("mug",), 0.657),
    "019_pitcher_base": YcbReference(
        "019_pitcher_base", 0.178, (0.1495, 0.1443, 0.2424), ("pitcher",), 0.764
    ),
    "002_master_chef_can": YcbReference(
        "002_master_chef_can",
        0.414,
        (0.1023, 0.1023, 0.1402),
        ("coffee_can", "coffee_can_lid"),
        added_height_m=_SPECS["coffee_can_lid"].extents_m[2]
        - _SPECS["coffee_can_lid"].dims_m["skirt_depth"]
        - _SPECS["coffee_can_lid"].dims_m["top_thickness"],
    ),
    "022_windex_bottle": YcbReference(
        "022_windex_bottle",
        1.022,
        (0.0950, 0.0809, 0.2698),
        ("spray_bottle", "spray_bottle_cap"),
        math.pi / 2,
    ),
    "026_sponge": YcbReference("026_sponge", 0.0062, (0.1112, 0.0791, 0.0190), ("sponge",)),
    "031_spoon": YcbReference("031_spoon", 0.030, (0.1957, 0.0415, 0.0210), ("spoon",)),
}

# Mass and extents of a model match its YCB figures within these (see models/sdf/objects/README).
MASS_TOLERANCE = 0.01
EXTENTS_TOLERANCE = 0.03


def _check_name(name: str, with_table: bool = False) -> None:
    known = OBJECT_NAMES + ((SUPPORT_SURFACE_NAME,) if with_table else ())
    if name not in known:
        raise ModelError(f"object '{name}' is not in the catalogue; objects: {allowed(known)}")


def object_spec(name: str) -> ObjectSpec:
    """The spec of one activity object; ModelError naming the valid objects otherwise."""
    _check_name(name)
    return _SPECS[name]


def object_sdf_uri(name: str) -> str:
    """``package://`` URI of an object's (or the table's) SDF model."""
    _check_name(name, with_table=True)
    if name == SUPPORT_SURFACE_NAME:
        return f"{_URI_ROOT}/table/table.sdf"
    return f"{_URI_ROOT}/objects/{name}/{name}.sdf"


def object_mesh_uri(name: str) -> str:
    """``package://`` URI of an object's (or the table's) visual and ray-casting mesh."""
    _check_name(name, with_table=True)
    if name == SUPPORT_SURFACE_NAME:
        return f"{_URI_ROOT}/table/table.obj"
    return f"{_URI_ROOT}/objects/{name}/{name}.obj"


@functools.cache
def object_mesh(name: str):
    """The committed mesh (object frame, metres) of an object or the table, loaded once.

    The returned ``trimesh.Trimesh`` is shared between callers (its ray-casting acceleration
    structure is built once): do not modify it; ``.copy()`` it first.
    """
    import trimesh

    from gaze_autonomy.scene.packages import resolve_uri

    path = resolve_uri(object_mesh_uri(name))
    mesh = trimesh.load(str(path), file_type="obj", force="mesh", process=False)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(f"'{path}' holds no triangle mesh; regenerate with `gaze-autonomy models`")
    return mesh


def center_of_mass_m(name: str) -> np.ndarray:
    """Centre of mass (3,) in the object frame, from the committed mesh (uniform density).

    Containers are empty, as in the paper.
    """
    return np.array(object_mesh(name).center_mass, dtype=float)
