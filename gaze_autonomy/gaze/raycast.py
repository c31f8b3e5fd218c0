"""The gaze object: the FIRST target a world ray hits (paper: "the first object to be
intersected by the 3D gaze vector"), the objects posed where they are now, the support
plane included.

For every ray the work is: transform the ray into each object's frame (one vectorised step
for all objects), keep the objects whose padded bounding box the ray enters before the
support plane's hit, cast all those (ray, object) pairs against the meshes in ONE call of
the targets' merged caster (Embree finds the triangle), take the exact float64 distance to
each triangle's plane, and keep the nearest. The same function serves a whole recording and
one online sample (N = 1, done on plain floats: the same operations in the same order, hence
the same numbers; in the sensor's update it saves 140–430 µs of a ~250 µs step against
numpy on one-row arrays: gaze/README.md, "Speed").

Optional angular tolerance (``cone_rad`` > 0, off by default): when the central ray hits no
object (it hits only the support, or nothing), rays on two cones around it (half-angles
cone/2 and cone, 8 rays each) are cast too, and the object hit on the inner cone (else the
outer one), the nearest if several, becomes the gaze object, as eye-tracking tools do to
absorb the tracker's 1–2° error. The paper's definition is the central ray alone.
"""

import math
from dataclasses import dataclass

import numpy as np

from gaze_autonomy.gaze import vec3
from gaze_autonomy.gaze.targets import GazeTargets

NO_TARGET = -1
_CONE_RAYS_PER_RING = 8
# Ray parameter by which a cast starts before the object's box and ends after it, so that
# float32 rounding of the start cannot put it past a mesh face lying on the box (1e-6 pad).
SEGMENT_MARGIN = 1e-4


@dataclass
class RayHits:
    """First hits of N rays: target index (-1 none; n = the support), distance, world point."""

    index: np.ndarray  # (N,) int
    distance_m: np.ndarray  # (N,) inf where no hit
    p_W_m: np.ndarray  # (N, 3) NaN where no hit


def rays_to_object_frames(
    origin_W: np.ndarray, dir_W: np.ndarray, p_WO: np.ndarray, R_WO: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and directions in each object's frame: (N, K, 3) each.

    ``p_WO`` (N, K, 3) and ``R_WO`` (N, K, 3, 3) are the objects' world poses at each ray's time.
    """
    # R_OW v = R_WOᵀ v.
    o_O = vec3.rotate_transposed(R_WO, origin_W[:, None, :] - p_WO)
    d_O = vec3.rotate_transposed(R_WO, dir_W[:, None, :])
    return o_O, d_O


def _box_span(o_O: np.ndarray, d_O: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Slab test: where each ray enters (t_in >= 0) and leaves (t_out) each box, (N, K) each;
    the ray meets the box where t_in <= t_out (never for NaN rays).

    Call with divide/invalid/overflow warnings off (1/0 = inf is intended).
    """
    inv = 1.0 / d_O
    t1 = (lo - o_O) * inv
    t2 = (hi - o_O) * inv
    # fmin/fmax skip the NaN of 0·inf (a ray parallel to a slab, starting on its face).
    t_in = np.fmax(np.fmax.reduce(np.fmin(t1, t2), axis=-1), 0.0)
    t_out = np.fmin.reduce(np.fmax(t1, t2), axis=-1)
    return t_in, t_out


def _support_distance(targets: GazeTargets, origin_W: np.ndarray, dir_W: np.ndarray):
    """Distance along each ray to the support plane inside its outline, inf where none. (N,).

    Call with divide/invalid/overflow warnings off.
    """
    t = (targets.support.height_m - origin_W[:, 2]) / dir_W[:, 2]
    # Ahead of the eye and finite (NaN rays and rays along the plane fail this).
    hit = (t > 0.0) & (t < np.inf)
    if targets.support_bounded:
        c, s = targets.support_cos_sin
        hx, hy = targets.support.half_extents_xy_m
        # The crossing relative to the outline's centre, turned into the outline's frame.
        px = origin_W[:, 0] + t * dir_W[:, 0] - targets.support.center_xy_m[0]
        py = origin_W[:, 1] + t * dir_W[:, 1] - targets.support.center_xy_m[1]
        hit &= (np.abs(px * c + py * s) <= hx) & (np.abs(py * c - px * s) <= hy)
    return np.where(hit, t, np.inf)


def _cast_segments(targets: GazeTargets, k, o_O, d_O, t_in, t_out) -> np.ndarray:
    """Triangles (M,) first hit by M rays, each in the frame of its object ``k`` and cut to
    that object's box: one call of the targets' merged caster, each ray shifted like its
    object's mesh (:meth:`GazeTargets._init_caster`); -1 where none."""
    start = np.maximum(t_in - SEGMENT_MARGIN, 0.0)
    return targets.caster.first_triangle(
        o_O + start[:, None] * d_O + targets.cast_shift_O[k], d_O, t_out - start + SEGMENT_MARGIN
    )


def cast_rays(
    targets: GazeTargets,
    origin_W: np.ndarray,
    dir_W: np.ndarray,
    p_WO: np.ndarray,
    R_WO: np.ndarray,
) -> RayHits:
    """First hits of N world rays (unit ``dir_W``) among the posed objects and the support.

    Rows with NaN rays hit nothing. Exact ties in distance go to the support, then to the
    lower object index. One ray (the online step) takes :func:`_cast_one_ray`, the same
    arithmetic on floats.
    """
    if len(origin_W) == 1:
        return _cast_one_ray(targets, origin_W, dir_W, p_WO, R_WO)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        best_t = _support_distance(targets, origin_W, dir_W)
        index = np.where(best_t < np.inf, targets.n_objects, NO_TARGET)
        if targets.n_objects:
            o_O, d_O = rays_to_object_frames(origin_W, dir_W, p_WO, R_WO)
            t_in, t_out = _box_span(o_O, d_O, targets.aabb_min_O, targets.aabb_max_O)
            # Only the objects whose box the ray enters before the support's hit.
            rows, k = np.nonzero((t_in <= t_out) & (t_in <= best_t[:, None]))
            if len(rows):
                o, d = o_O[rows, k], d_O[rows, k]
                tri = _cast_segments(targets, k, o, d, t_in[rows, k], t_out[rows, k])
                normal = targets.triangle_normal[tri]
                # The ray meets the triangle's plane n · p = n · v0 at (n · v0 - n · o) / (n · d).
                t = (targets.triangle_offset[tri] - vec3.dot(o, normal)) / vec3.dot(d, normal)
                t_obj = np.full(t_in.shape, np.inf)
                t_obj[rows, k] = np.where((tri >= 0) & ~np.isnan(t), t, np.inf)
                # argmin: the first of equal distances, i.e. the lower object index.
                nearest = t_obj.argmin(axis=1)
                t_nearest = t_obj.min(axis=1)
                nearer = t_nearest < best_t
                best_t = np.where(nearer, t_nearest, best_t)
                index = np.where(nearer, nearest, index)
        p_W = origin_W + np.where(best_t < np.inf, best_t, np.nan)[:, None] * dir_W
    return RayHits(index=index, distance_m=best_t, p_W_m=p_W)


def _fmin(a: float, b: float) -> float:
    """np.fmin of floats: the other one where one is NaN."""
    return b if a != a else a if b != b or a <= b else b


def _fmax(a: float, b: float) -> float:
    """np.fmax of floats."""
    return b if a != a else a if b != b or a >= b else b


def _divide(a: float, b: float) -> float:
    """a / b as IEEE (and numpy) divides: ±inf or NaN for b = ±0, where Python raises."""
    if b == 0.0:
        if a == 0.0 or a != a:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)
    return a / b


def _cast_one_ray(targets: GazeTargets, origin_W, dir_W, p_WO, R_WO) -> RayHits:
    """:func:`cast_rays` of one ray, on plain floats (:func:`cast_one_ray_floats`)."""
    index, best_t, p_W = cast_one_ray_floats(
        targets, origin_W[0].tolist(), dir_W[0].tolist(), p_WO[0].tolist(), R_WO[0].tolist())
    return RayHits(index=np.array([index]), distance_m=np.array([best_t]), p_W_m=np.array([p_W]))


def cast_one_ray_floats(targets: GazeTargets, origin_W, dir_W, p_WO, R_WO):
    """:func:`cast_rays` of one ray on plain floats: (index, distance, world point) of its
    first hit from origin (3 floats), unit direction (3), and the objects' positions (K lists
    of 3) and rotations (K nested 3 × 3 lists). Each vectorised operation of the batch is done
    in the same order, so the same numbers (tests/test_gaze_geometry.py checks it bit for bit).

    Objects whose bounding sphere the ray line misses, or meets only behind the eye or past
    the support's hit, are skipped before their frame change: such a ray cannot enter the
    box inside the sphere, so the candidates are those of the box test.
    """
    ox, oy, oz = origin_W
    dx, dy, dz = dir_W
    # _support_distance
    best_t = math.inf
    t = _divide(targets.support.height_m - oz, dz)
    if 0.0 < t < math.inf:
        if targets.support_bounded:
            c, s = targets.support_cos_sin
            hx, hy = targets.support.half_extents_xy_m
            px = ox + t * dx - targets.support.center_xy_m[0]
            py = oy + t * dy - targets.support.center_xy_m[1]
            if abs(px * c + py * s) <= hx and abs(py * c - px * s) <= hy:
                best_t = t
        else:
            best_t = t
    index = targets.n_objects if best_t < math.inf else NO_TARGET
    # rays_to_object_frames and _box_span, object by object
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    prune = length > 0.0
    candidates = []
    for k, (p, R, r, lo, hi) in enumerate(
        zip(p_WO, R_WO, targets.bounding_radius_m,
            targets.aabb_min_O_floats, targets.aabb_max_O_floats, strict=True)
    ):
        if prune:
            wx, wy, wz = p[0] - ox, p[1] - oy, p[2] - oz
            ww = wx * wx + wy * wy + wz * wz
            along = (wx * dx + wy * dy + wz * dz) / length  # metres to the point nearest p_WO
            # Slack far above the rounding of these sums (~1e-16 ww).
            reach = r + 1e-6 + 1e-12 * ww
            if (
                ww - along * along > reach * reach
                or along < -reach
                or (along - reach) / length > best_t
            ):
                continue
        o_O = vec3.rotate_transposed_floats(R, (ox - p[0], oy - p[1], oz - p[2]))
        d_O = vec3.rotate_transposed_floats(R, (dx, dy, dz))
        near, far = [], []
        for j in range(3):
            inv = _divide(1.0, d_O[j])
            t1 = (lo[j] - o_O[j]) * inv
            t2 = (hi[j] - o_O[j]) * inv
            near.append(_fmin(t1, t2))
            far.append(_fmax(t1, t2))
        t_in = _fmax(_fmax(_fmax(near[0], near[1]), near[2]), 0.0)
        t_out = _fmin(_fmin(far[0], far[1]), far[2])
        if t_in <= t_out and t_in <= best_t:
            candidates.append((k, o_O, d_O, t_in, t_out))
    if candidates:
        # _cast_segments on floats: start = max(t_in - margin, 0), origin o + start d + shift.
        origins, directions, max_t = [], [], []
        for k, o_O, d_O, t_in, t_out in candidates:
            start = max(t_in - SEGMENT_MARGIN, 0.0)
            shift = targets.cast_shift_O_floats[k]
            origins.append([o_O[j] + start * d_O[j] + shift[j] for j in range(3)])
            directions.append(d_O)
            max_t.append(t_out - start + SEGMENT_MARGIN)
        tri = targets.caster.first_triangle(
            np.array(origins), np.array(directions), np.array(max_t)
        ).tolist()
        t_nearest, nearest = math.inf, NO_TARGET
        for (k, o_O, d_O, _, _), i in zip(candidates, tri, strict=True):
            if i < 0:
                continue
            normal = targets.triangle_normal_floats[i]
            t = _divide(
                targets.triangle_offset_floats[i] - vec3.dot_floats(o_O, normal),
                vec3.dot_floats(d_O, normal),
            )
            if t < t_nearest:
                t_nearest, nearest = t, k
        if t_nearest < best_t:
            best_t, index = t_nearest, nearest
    if best_t < math.inf:
        return index, best_t, (ox + best_t * dx, oy + best_t * dy, oz + best_t * dz)
    return index, best_t, (math.nan, math.nan, math.nan)


def _cone_directions(dir_W: np.ndarray, cone_rad: float) -> np.ndarray:
    """(N, 16, 3) unit rays: 8 on the cone of half-angle cone/2 around each ray, then 8 on cone."""
    # A unit vector perpendicular to d: cross with the world axis least aligned with it.
    axis = np.eye(3)[np.argmin(np.abs(dir_W), axis=1)]
    u = np.cross(dir_W, axis)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(dir_W, u)
    phi = 2.0 * np.pi * np.arange(_CONE_RAYS_PER_RING) / _CONE_RAYS_PER_RING
    alpha = np.repeat([0.5 * cone_rad, cone_rad], _CONE_RAYS_PER_RING)
    phi = np.tile(phi, 2)
    rays = (
        np.cos(alpha)[None, :, None] * dir_W[:, None, :]
        + (np.sin(alpha) * np.cos(phi))[None, :, None] * u[:, None, :]
        + (np.sin(alpha) * np.sin(phi))[None, :, None] * v[:, None, :]
    )
    return rays


def cast_gaze(
    targets: GazeTargets,
    origin_W: np.ndarray,
    dir_W: np.ndarray,
    p_WO: np.ndarray,
    R_WO: np.ndarray,
    cone_rad: float = 0.0,
) -> RayHits:
    """The gaze object of N rays: :func:`cast_rays`, plus the angular tolerance if ``cone_rad``."""
    hits = cast_rays(targets, origin_W, dir_W, p_WO, R_WO)
    if cone_rad <= 0.0:
        return hits
    retry = np.flatnonzero(
        ((hits.index == NO_TARGET) | (hits.index == targets.n_objects))
        & np.isfinite(dir_W).all(axis=1)
    )
    if len(retry) == 0:
        return hits
    rays = _cone_directions(dir_W[retry], cone_rad)
    n_r = rays.shape[1]
    ring = cast_rays(
        targets,
        np.repeat(origin_W[retry], n_r, axis=0),
        rays.reshape(-1, 3),
        np.repeat(p_WO[retry], n_r, axis=0),
        np.repeat(R_WO[retry], n_r, axis=0),
    )
    ring_index = ring.index.reshape(-1, n_r)
    on_object = (ring_index >= 0) & (ring_index < targets.n_objects)
    dist = np.where(on_object, ring.distance_m.reshape(-1, n_r), np.inf)
    # The inner cone wins over the outer one; within a cone, the nearest hit.
    inner, outer = dist[:, :_CONE_RAYS_PER_RING], dist[:, _CONE_RAYS_PER_RING:]
    best = np.where(
        np.isfinite(inner).any(axis=1),
        np.argmin(inner, axis=1),
        _CONE_RAYS_PER_RING + np.argmin(outer, axis=1),
    )
    found = np.isfinite(dist[np.arange(len(retry)), best])
    rows = retry[found]
    flat = np.flatnonzero(found) * n_r + best[found]
    hits.index[rows] = ring.index[flat]
    hits.distance_m[rows] = ring.distance_m[flat]
    hits.p_W_m[rows] = ring.p_W_m[flat]
    return hits
