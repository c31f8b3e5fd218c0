"""Meshcat overlays of the closed loop: the gaze ray and its hit, each object's probability of
being the target (a green fill, as wide as the probability, in a grey disc under the object),
and a caption (the robot's mode and primitive, the person's intent).

Meshcat recordings (``StaticHtml``) replay transforms and properties, not objects added while
recording, so every overlay object is created once, in the constructor, and only moved,
recoloured or hidden afterwards (each change also saved at the context's time). Drake's
Meshcat has no text, so the caption is kept as a timeline (:func:`caption_timeline`) and put
into the recording's HTML as a small element that follows the replay's clock
(:func:`add_caption_to_html`); live, the ``simulate`` command prints it.
"""

import json

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.recording.types import VERBS

ROOT = "/loop"
RAY_MISS_LENGTH_M = 1.0  # drawn length of a ray that hits nothing
RAY_RADIUS_M = 0.002
HIT_RADIUS_M = 0.008
HALO_RADIUS_M = 0.075
HALO_HEIGHT_M = 0.004
PUBLISH_PERIOD_S = 1.0 / 30.0  # the recordings' frame rate
HALO_RGBA = (0.55, 0.55, 0.6, 0.25)  # the disc under each object
FILL_RGBA = (0.1, 0.85, 0.2, 0.85)  # its green fill, as wide as the probability
SHOWN_BELOW = 0.02  # a fill narrower than this is hidden


def fill_scale(p: float) -> list:
    """The green fill's scale (x, y, z) for probability ``p``: its radius is p times the
    disc's (its area p²), z unchanged; NaN counts as 0. Recordings replay transforms, scales
    and visibility (a colour change is not a recorded track), so the probability is shown as
    the fill's size."""
    p = float(np.clip(np.nan_to_num(p, nan=0.0), 0.0, 1.0))
    return [max(p, SHOWN_BELOW), max(p, SHOWN_BELOW), 1.0]


def target_probabilities(pair: np.ndarray, names, objects) -> np.ndarray:
    """(len(objects),) each object's probability of being the target: the sum over verbs of
    its slot's pair probabilities (the largest slot if it appears twice); 0 if in no slot."""
    p = np.nan_to_num(np.asarray(pair, dtype=float).reshape(len(VERBS), len(names)), nan=0.0)
    marginal = p.sum(axis=0)
    out = np.zeros(len(objects))
    for j, name in enumerate(names):
        if name in objects:
            k = objects.index(name)
            out[k] = max(out[k], marginal[j])
    return out


def ray_pose(origin, direction, hit):
    """(pose, length) of the drawn ray: a unit cylinder along its z, scaled to ``length``,
    from the eye to ``hit`` (or :data:`RAY_MISS_LENGTH_M` long); None if the ray is invalid."""
    o, d, h = (np.asarray(v, dtype=float) for v in (origin, direction, hit))
    if not (np.isfinite(o).all() and np.isfinite(d).all()) or np.linalg.norm(d) == 0:
        return None
    d = d / np.linalg.norm(d)
    length = float(np.linalg.norm(h - o)) if np.isfinite(h).all() else RAY_MISS_LENGTH_M
    return RigidTransform(RotationMatrix.MakeFromOneVector(d, 2), o + 0.5 * length * d), length


class LoopOverlays(LeafSystem):
    """Draws the loop's state into Meshcat, every ``period_s`` and at initialisation.

    Input ports:
        gaze_ray (6): the GazeRayReconstructor's (origin, unit direction; NaN invalid).
        hit_point (3): the GazeObjectSensor's (NaN when the ray hits nothing).
        pair_probabilities (16), target_names (abstract tuple of 4 str): what drives the
            executor (the recogniser adapter's, or another trigger's).
        body_poses (abstract): the station's, to put each object's halo under it.
        mode (1), current_primitive (abstract str): the executor's.
        intent (8): the operator's (for the caption).

    No state: a publish event writes to Meshcat and nothing else. Paths under ``/loop``:
    ``ray``, ``hit``, ``halo/<object>`` and its ``fill``.
    """

    def __init__(self, meshcat, object_names, plant, period_s: float = PUBLISH_PERIOD_S):
        super().__init__()
        self._meshcat = meshcat
        self._names = tuple(object_names)
        self._bodies = [int(plant.GetBodyByName(n).index()) for n in self._names]
        self._ray = self.DeclareVectorInputPort("gaze_ray", 6)
        self._hit = self.DeclareVectorInputPort("hit_point", 3)
        self._pair = self.DeclareVectorInputPort("pair_probabilities", 4 * len(VERBS))
        self._targets = self.DeclareAbstractInputPort("target_names",
                                                      AbstractValue.Make(("",) * 4))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._mode = self.DeclareVectorInputPort("mode", 1)
        self._primitive = self.DeclareAbstractInputPort("current_primitive",
                                                        AbstractValue.Make(""))
        self._intent = self.DeclareVectorInputPort("intent", 8)
        meshcat.SetObject(f"{ROOT}/ray", Cylinder(RAY_RADIUS_M, 1.0),
                          Rgba(1.0, 0.35, 0.0, 0.9))
        meshcat.SetObject(f"{ROOT}/hit", Sphere(HIT_RADIUS_M), Rgba(1.0, 0.1, 0.0, 1.0))
        for name in self._names:
            meshcat.SetObject(self.halo_path(name), Cylinder(HALO_RADIUS_M, HALO_HEIGHT_M),
                              Rgba(*HALO_RGBA))
            meshcat.SetObject(self.fill_path(name), Cylinder(HALO_RADIUS_M, HALO_HEIGHT_M),
                              Rgba(*FILL_RGBA))
            # Just above the grey disc, so that it is drawn over it.
            meshcat.SetTransform(self.fill_path(name), RigidTransform([0.0, 0.0, HALO_HEIGHT_M]))
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._publish)

    @staticmethod
    def halo_path(name: str) -> str:
        return f"{ROOT}/halo/{name}"

    @staticmethod
    def fill_path(name: str) -> str:
        """The green fill: a child of the halo, so it moves with it."""
        return f"{ROOT}/halo/{name}/fill"

    def _publish(self, context):
        t = context.get_time()
        m = self._meshcat
        ray = np.asarray(self._ray.Eval(context))
        hit = np.asarray(self._hit.Eval(context))
        drawn = ray_pose(ray[:3], ray[3:], hit)
        m.SetProperty(f"{ROOT}/ray", "visible", drawn is not None, t)
        if drawn is not None:
            m.SetTransform(f"{ROOT}/ray", drawn[0], t)
            # As the recording replay does: the unit cylinder scaled to the ray's length.
            m.SetProperty(f"{ROOT}/ray/<object>", "scale", [1.0, 1.0, drawn[1]], t)
        shown = bool(np.isfinite(hit).all())
        m.SetProperty(f"{ROOT}/hit", "visible", shown, t)
        if shown:
            m.SetTransform(f"{ROOT}/hit", RigidTransform(hit), t)
        p = target_probabilities(self._pair.Eval(context), self._targets.Eval(context),
                                 self._names)
        poses = self._poses.Eval(context)
        for k, name in enumerate(self._names):
            X_WO = poses[self._bodies[k]]
            p_base = X_WO.translation() + [0.0, 0.0, HALO_HEIGHT_M / 2]
            # Upright under the object's base, whichever way the object is turned.
            R = RotationMatrix.MakeZRotation(X_WO.rotation().ToRollPitchYaw().yaw_angle())
            m.SetTransform(self.halo_path(name), RigidTransform(R, p_base), t)
            m.SetProperty(self.fill_path(name), "visible", bool(p[k] >= SHOWN_BELOW), t)
            m.SetProperty(self.fill_path(name) + "/<object>", "scale", fill_scale(p[k]), t)


def caption_timeline(status, intents) -> list:
    """[(t_s, caption)] from the executor's status changes ``[(t_s, text)]`` and the
    operator's intent onsets ``[(t_s, text)]``: each caption names both, time-ordered."""
    merged = sorted([(t, "robot", s) for t, s in status] + [(t, "person", s) for t, s in intents],
                    key=lambda e: e[0])
    robot, person, out = "idle", "", []
    for t, who, text in merged:
        if who == "robot":
            robot = text
        else:
            person = text
        out.append((float(t), f"robot: {robot}\nperson wants: {person or '-'}"))
    return out


def add_caption_to_html(page: str, timeline) -> str:
    """The recording's HTML with a caption box showing ``timeline``'s text at the replay's
    time (read from meshcat's animator, the clock its time slider shows)."""
    # "</" escaped so that no caption can close the script element.
    data = json.dumps([[round(t, 3), text] for t, text in timeline]).replace("</", "<\\/")
    block = (
        '<div id="loop-caption" style="position:fixed;top:8px;left:8px;padding:6px 10px;'
        'background:rgba(255,255,255,0.85);font:14px sans-serif;white-space:pre;z-index:10;'
        'pointer-events:none"></div>\n<script>\n(function () {\n'
        f"  const captions = {data};\n"
        '  const box = document.getElementById("loop-caption");\n'
        "  function now() {\n"
        "    try { return Math.max(0, ...viewer.animator.actions.map(a => a.time)); }\n"
        "    catch (e) { return 0; }\n  }\n"
        "  setInterval(function () {\n    const t = now();\n    let text = '';\n"
        "    for (const [ts, s] of captions) { if (ts <= t + 1e-6) text = s; else break; }\n"
        "    box.textContent = 't = ' + t.toFixed(1) + ' s\\n' + text;\n  }, 100);\n})();\n"
        "</script>\n"
    )
    index = page.rfind("</body>")
    if index < 0:
        return page + block
    return page[:index] + block + page[index:]

