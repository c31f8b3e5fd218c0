"""The arm's serial chain in numpy: joint frames and the grasp frame for many states at once.

The planner samples every trajectory (20 ms) for its tool speed and its collision check points;
asking the plant for a Jacobian per sample cost ≈ 30 µs each (a tenth of a typical trigger's
planning). ``ArmChain`` holds the chain's constant transforms, read once from a plant: the
arm base in the world ``X_WB``, and for joint i the pose of its frame F_i in its parent body
``X_PF[i]``, its axis ``axes[i]`` (in F_i, which coincides with the child frame M_i at 0), the
child body in M_i ``X_MC[i]``, and the grasp frame G in the last child body ``X_CG``. A
revolute joint turns M_i about the axis by q_i, so ``X_W(C_i) = X_W(C_{i-1}) X_PF R(q_i) X_MC``.
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.scene import arm as arm_models


@dataclass(frozen=True)
class ArmChain:
    """Constant transforms of the arm's 7 revolute joints and the grasp frame (see module)."""

    X_WB: np.ndarray  # (4, 4) parent body of joint 1 (the arm base) in the world
    X_PF: np.ndarray  # (7, 4, 4)
    axes: np.ndarray  # (7, 3) unit axes in F_i
    X_MC: np.ndarray  # (7, 4, 4)
    X_CG: np.ndarray  # (4, 4) grasp frame in the last child body


def arm_chain(plant, plant_context, arm_instance, grasp_frame) -> ArmChain:
    """The chain of ``arm_instance``'s joints (``GEN3_JOINT_NAMES`` in order) up to
    ``grasp_frame``, read from ``plant`` (its base and G poses from ``plant_context``: the
    base is welded, G is rigidly attached to the last link)."""
    joints = [plant.GetJointByName(n, arm_instance) for n in arm_models.GEN3_JOINT_NAMES]
    X_PF = np.array([j.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
                     for j in joints])
    X_MC = np.array([j.frame_on_child().GetFixedPoseInBodyFrame().inverse().GetAsMatrix4()
                     for j in joints])
    axes = np.array([np.asarray(j.revolute_axis(), dtype=float) for j in joints])
    X_WB = joints[0].parent_body().EvalPoseInWorld(plant_context).GetAsMatrix4()
    X_WC7 = joints[-1].child_body().EvalPoseInWorld(plant_context)
    X_CG = X_WC7.InvertAndCompose(grasp_frame.CalcPoseInWorld(plant_context)).GetAsMatrix4()
    return ArmChain(X_WB, X_PF, axes / np.linalg.norm(axes, axis=1, keepdims=True), X_MC, X_CG)


def _rotations(axes, q) -> np.ndarray:
    """R(axis_i, q_ni) (N, 7, 3, 3), Rodrigues."""
    K = np.zeros((7, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    K = K - np.swapaxes(K, 1, 2)
    KK = K @ K
    s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * KK


def link_poses(chain: ArmChain, q) -> tuple[np.ndarray, np.ndarray]:
    """World poses of the joint frames F_i (N, 7, 4, 4) and of the child bodies C_i
    (N, 7, 4, 4) for joint positions ``q`` (N, 7)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = len(q)
    R = _rotations(chain.axes, q)
    turn = np.zeros((n, 7, 4, 4))
    turn[:, :, :3, :3] = R
    turn[:, :, 3, 3] = 1.0
    X_WF = np.empty((n, 7, 4, 4))
    X_WC = np.empty((n, 7, 4, 4))
    X_WP = np.broadcast_to(chain.X_WB, (n, 4, 4))
    for i in range(7):
        X_WF[:, i] = X_WP @ chain.X_PF[i]
        X_WC[:, i] = X_WF[:, i] @ turn[:, i] @ chain.X_MC[i]
        X_WP = X_WC[:, i]
    return X_WF, X_WC


def grasp_poses(chain: ArmChain, q) -> np.ndarray:
    """World poses of the grasp frame G (N, 4, 4)."""
    _, X_WC = link_poses(chain, q)
    return X_WC[:, -1] @ chain.X_CG


def grasp_speeds_m_s(chain: ArmChain, q, v) -> np.ndarray:
    """Speed (N,) of the grasp frame's origin for joint states ``q``, ``v`` (N, 7):
    |Σ_i v_i a_i × (p_G − o_i)|, with a_i and o_i joint i's world axis and origin."""
    v = np.atleast_2d(np.asarray(v, dtype=float))
    X_WF, X_WC = link_poses(chain, q)
    p_WG = (X_WC[:, -1] @ chain.X_CG)[:, :3, 3]  # (N, 3)
    a_W = np.einsum("nikl,il->nik", X_WF[:, :, :3, :3], chain.axes)  # (N, 7, 3)
    arm = p_WG[:, None, :] - X_WF[:, :, :3, 3]  # (N, 7, 3)
    velocity = np.einsum("ni,nik->nk", v, np.cross(a_W, arm))
    return np.linalg.norm(velocity, axis=1)


def reach_sphere(chain: ArmChain, frame: str = "G") -> tuple[np.ndarray, float, np.ndarray]:
    """(centre (3,), radius, p (3,)): a world sphere that a point of the last link never
    leaves, whatever the joint angles; the point is the grasp frame's origin (``frame`` "G")
    or joint 7's ("wrist"), and ``p`` is where that point is in the grasp frame G.

    Joint 2's origin turns on a circle about joint 1's axis (radius r1, centre c on that
    axis), and the point is at most L from it, L the sum of the constant distances between
    consecutive joint origins from joint 2 on (and from joint 7's to G for "G"). So it stays
    within L + r1 of c (the triangle inequality; joint limits only shrink it). A goal whose
    point is farther is out of reach for certain, before any IK. The wrist's sphere bounds a
    goal whose orientation is given too (joint 7's origin is fixed in G): a set-down's
    upright gripper reaches ~25 cm less far than the arm stretched flat."""
    X_WF, X_WC = link_poses(chain, np.zeros(7))
    p = X_WF[0, :, :3, 3]
    X_WG = X_WC[0, -1] @ chain.X_CG
    links = np.linalg.norm(np.diff(p[1:], axis=0), axis=1).sum()
    if frame == "G":
        links += np.linalg.norm(X_WG[:3, 3] - p[-1])
        p_G = np.zeros(3)
    elif frame == "wrist":
        p_G = (np.linalg.inv(X_WG) @ np.append(p[-1], 1.0))[:3]
    else:
        raise ValueError(f"frame '{frame}': 'G' or 'wrist'")
    axis_1 = X_WF[0, 0, :3, :3] @ chain.axes[0]
    centre = p[0] + ((p[1] - p[0]) @ axis_1) * axis_1
    return centre, float(links + np.linalg.norm(p[1] - centre)), p_G
