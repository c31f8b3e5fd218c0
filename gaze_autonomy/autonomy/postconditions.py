"""Post-conditions: did a primitive do what it is for, judged in the simulated world.

``monitor(post, obs, acc)`` folds one observation made during a monitored stage into the
accumulator ``acc`` (a dict of running minima / maxima); ``check(post, obs, acc)`` judges
the final observation and the accumulator: ``(met, detail)``. An observation ``Observation``
holds the objects' world poses and what the gripper holds.
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.autonomy import geometry as geo

HELD_POSE_TOL_M = 0.01
HELD_POSE_TOL_RAD = np.deg2rad(10.0)
PLACED_TOL_M = 0.02
UPRIGHT_TOL_RAD = np.deg2rad(5.0)
REST_HEIGHT_TOL_M = 0.004
SEAT_TOL_M = 0.004
SEAT_TILT_TOL_RAD = np.deg2rad(5.0)
TILT_SHORTFALL_RAD = np.deg2rad(5.0)
POURING_TILT_RAD = np.deg2rad(20.0)
AIM_TOL_M = 0.03


@dataclass(frozen=True)
class Observation:
    object_poses_W: dict
    held: str


def _seat(obs, lid, container):
    return obs.object_poses_W[container] @ geo.frame_in_object(container, "lid_seat")


def _inside_margin(obs, point_W, container) -> float:
    """How far a world point is inside a container's cavity (m; < 0: outside)."""
    r, rim = geo.mouth(container)
    X = obs.object_poses_W[container]
    p = np.linalg.inv(X) @ np.append(point_W, 1.0)
    return float(min(r - np.hypot(p[0], p[1]), rim - p[2], p[2]))


def _fold(acc, key, value, fn):
    acc[key] = value if key not in acc else fn(acc[key], value)


def monitor(post, obs: Observation, acc: dict) -> None:
    """Folds an observation made during a monitored stage into ``acc``."""
    X_WO = obs.object_poses_W[post.obj]
    if post.kind == "spoon_inside":
        bowl = (X_WO @ geo.frame_in_object("spoon", "bowl"))[:3, 3]
        _fold(acc, "inside_min_m", _inside_margin(obs, bowl, post.target), min)
        _fold(acc, "samples", 1, lambda a, b: a + b)
    elif post.kind == "poured":
        tilt = geo.tilt_rad(X_WO)
        _fold(acc, "tilt_max_rad", tilt, max)
        if tilt >= POURING_TILT_RAD:
            p = (X_WO @ geo.frame_in_object(post.obj, post.params["point"]))[:3, 3]
            r, _ = geo.mouth(post.target)
            c = obs.object_poses_W[post.target][:3, 3]
            _fold(acc, "over_mouth_min_m", r - float(np.hypot(*(p - c)[:2])), min)
    elif post.kind == "sprayed":
        p = (X_WO @ np.append(post.params["nozzle_B"], 1))[:3]
        d = X_WO[:3, :3] @ post.params["dir_B"]
        w = post.params["target_W"] - p
        miss = float(np.linalg.norm(w - (w @ d) * d)) if w @ d > 0 else np.inf
        _fold(acc, "aim_miss_min_m", miss, min)


def check(post, obs: Observation, acc: dict) -> tuple[bool, str]:
    """Whether ``post`` holds now (with what was monitored), and a one-line detail."""
    met, detail = _check(post, obs, acc)
    return bool(met), detail


def _check(post, obs: Observation, acc: dict):
    kind, obj = post.kind, post.obj
    X_WO = obs.object_poses_W[obj]
    held_ok = obs.held == obj
    if kind == "grasped":
        return held_ok, f"held: {obs.held or 'nothing'}"
    if kind == "held_at":
        X_goal = post.params["X_WO"]
        d = float(np.linalg.norm(X_WO[:3, 3] - X_goal[:3, 3]))
        a = geo.angle_between(X_WO[:3, :3], X_goal[:3, :3])
        ok = held_ok and d <= HELD_POSE_TOL_M and a <= HELD_POSE_TOL_RAD
        return ok, f"held {held_ok}, {d * 1e3:.1f} mm / {np.rad2deg(a):.1f} deg from the goal"
    if kind == "placed":
        spot = np.asarray(post.params["spot_W"])
        d = float(np.linalg.norm(X_WO[:2, 3] - spot))
        tilt = geo.tilt_rad(X_WO)
        dz = float(X_WO[2, 3] - post.params["table_z"])
        ok = (not held_ok and d <= PLACED_TOL_M and tilt <= UPRIGHT_TOL_RAD
              and abs(dz) <= REST_HEIGHT_TOL_M)
        return ok, (f"released {not held_ok}, {d * 1e3:.1f} mm from the spot, tilt "
                    f"{np.rad2deg(tilt):.1f} deg, {dz * 1e3:.1f} mm above the top")
    if kind == "seated":
        X_seat = _seat(obs, obj, post.target)
        d = float(np.linalg.norm(X_WO[:3, 3] - X_seat[:3, 3]))
        tilt = float(np.arccos(np.clip(X_WO[:3, 2] @ X_seat[:3, 2], -1, 1)))
        released = post.params.get("released", True)
        ok = d <= SEAT_TOL_M and tilt <= SEAT_TILT_TOL_RAD and (held_ok != released)
        return ok, (f"{d * 1e3:.1f} mm / {np.rad2deg(tilt):.1f} deg from the seat, "
                    f"held {held_ok}")
    if kind == "lifted_off":
        X_seat = _seat(obs, obj, post.target)
        dz = float(X_WO[2, 3] - X_seat[2, 3])
        ok = held_ok and dz >= post.params["lift_m"]
        return ok, f"held {held_ok}, {dz * 1e3:.1f} mm above the seat"
    if kind == "twisted":
        # The cap's turn in the world (the gripper's twist): the container, which nothing
        # steadies (the person's other hand would), may turn with it; that share is reported.
        yaw = float(np.arctan2(X_WO[1, 0], X_WO[0, 0]))
        turned = float(np.angle(np.exp(1j * (yaw - post.params["start_world_yaw_rad"]))))
        X_rel = np.linalg.inv(obs.object_poses_W[post.target]) @ X_WO
        relative = float(np.angle(np.exp(1j * (np.arctan2(X_rel[1, 0], X_rel[0, 0])
                                                - post.params["start_yaw_rad"]))))
        X_seat = _seat(obs, obj, post.target)
        d = float(np.linalg.norm(X_WO[:3, 3] - X_seat[:3, 3]))
        want = post.params["yaw_rad"]
        ok = held_ok and abs(turned - want) <= np.deg2rad(10.0) and d <= SEAT_TOL_M
        return ok, (f"held {held_ok}, turned {np.rad2deg(turned):.0f} of "
                    f"{np.rad2deg(want):.0f} deg ({np.rad2deg(relative):.0f} relative to the "
                    f"{post.target}), {d * 1e3:.1f} mm from the seat")
    if kind == "spoon_inside":
        inside = acc.get("inside_min_m", -np.inf)
        ok = held_ok and inside >= 0.0 and acc.get("samples", 0) > 0
        return ok, f"held {held_ok}, bowl inside by >= {inside * 1e3:.1f} mm throughout"
    if kind == "poured":
        tilt = acc.get("tilt_max_rad", 0.0)
        over = acc.get("over_mouth_min_m", -np.inf)
        ok = (held_ok and tilt >= post.params["tilt_rad"] - TILT_SHORTFALL_RAD and over >= 0.0)
        return ok, (f"held {held_ok}, tilted {np.rad2deg(tilt):.0f} deg, pour point inside "
                    f"the mouth by >= {over * 1e3:.1f} mm")
    if kind == "sprayed":
        miss = acc.get("aim_miss_min_m", np.inf)
        return held_ok and miss <= AIM_TOL_M, f"held {held_ok}, nozzle aim misses by " \
            f"{miss * 1e3:.0f} mm"
    raise ValueError(f"unknown post-condition '{kind}'")
