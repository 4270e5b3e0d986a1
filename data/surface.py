"""The robot's touchable surface: candidate contact points with inward normals, per body.

A contact localiser searches the surface for the point and force that explain a joint-torque
residual (Manuelli and Tedrake, "Localizing external contact using proprioceptive sensors",
IROS 2016; Han and Kim, 2023, precompute the same candidates from the meshes). The points come
from each body's collision geometry as the URDF states it, loaded through Pinocchio's geometry
model (coal meshes and boxes; example-robot-data ships the Panda's collision meshes), sampled
evenly over the area at the robot table's spacing (`RobotSpec.surface_spacing`) or at a spacing per
body (`noise_spacing`: as fine as the joint-torque noise can resolve, within a point budget). A robot whose
meshes cannot be loaded falls back to the table's own primitive: a cylinder around each body's
joint axis over its touch-site heights and radius (`RobotSpec.sites`).

Points and normals are expressed in the frame of the joint that carries the body (the frame
`RobotModel.point_jacobians` takes); body n + 1 is the hand, which rides on joint n. The
normal points *into* the body: the direction a human finger can push.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from contactbench.data.robots import RobotSpec

#: Candidates drawn per spacing^2 of area before thinning to one per spacing-sized cell (evenness).
_OVERSAMPLE = 12
_SEED = 0  # the sampling is deterministic: one surface per robot and spacing


@dataclass(frozen=True)
class Surface:
    """Candidate contact points of a robot.

    Attributes
    ----------
    body : ndarray of int, shape (K,)
        Body of each point: 1..n the links, n + 1 the hand.
    joint : ndarray of int, shape (K,)
        The joint whose frame the point is given in (the hand's is n).
    points : ndarray, shape (K, 3)
        Positions in that joint's frame, m.
    normals : ndarray, shape (K, 3)
        Unit inward surface normals in that joint's frame.
    source : str
        ``"mesh"`` (collision geometry) or ``"primitive"`` (the table's cylinders).
    """

    body: np.ndarray
    joint: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    source: str

    @property
    def bodies(self) -> np.ndarray:
        """The distinct bodies, ascending."""
        return np.unique(self.body)

    def __len__(self) -> int:
        return int(self.body.size)


def robot_surface(robot: RobotSpec, *, spacing: float | Mapping[int, float] | None = None,
                  hand: bool | None = None) -> Surface:
    """The candidate surface of a table robot (cached per robot, spacing and hand).

    Parameters
    ----------
    robot : RobotSpec
    spacing : float or mapping {body: float}, optional
        Distance between neighbouring candidates, m: one for every body, or one per body (a body
        left out gets the table's); default the table's ``surface_spacing``.
    hand : bool, optional
        Include the hand (default: the table's ``hand``).
    """
    default = float(robot.surface_spacing)
    if spacing is None or not isinstance(spacing, Mapping):
        default = default if spacing is None else float(spacing)
        spacing = {}
    per_body = tuple(sorted((int(b), float(s)) for b, s in spacing.items()))
    for value in (default, *(s for _, s in per_body)):
        if not value > 0:
            raise ValueError(f"surface spacing must be > 0 m, got {value}")
    key = (robot.name, robot.urdf, robot.joints)
    _SPECS[key] = robot
    return _surface(key, default, per_body, robot.hand if hand is None else bool(hand))


def noise_spacing(robot: RobotSpec, sigma, *, push: float = 10.0, coarsest: float | None = None,
                  finest: float = 0.005, max_points: int = 3000, hand: bool | None = None) -> dict[int, float]:
    """Per body, the candidate spacing the joint-torque noise can resolve (m), within a point budget.

    A force F at point p shows on joint i as tau_i = (p - o_i) . (F x z_i), so moving the point by
    dp changes it by (F x z_i) . dp, at most |F| |dp| whatever the lever arm. A candidate stands
    for the points within half a spacing of it; for that offset to change no joint the body drives
    (joints 1..j, j the joint carrying it) by more than about one noise sigma under a nominal
    ``push``, the spacing is 2 min_{i <= j} sigma_i / |F|: the quietest driven joint sets it, so
    the wrist bodies (behind joints 6-7 with 0.01-0.02 Nm noise) need millimetres and link 1
    (0.1-0.4 Nm) is fine at the table's spacing.

    The spacing is then kept between ``finest`` and ``coarsest``, and where the whole surface
    would exceed ``max_points`` candidates (the streaming update's cost grows with them) the
    finest spacing is raised until it fits: the bodies that want the finest grid are coarsened
    first, the others keep theirs.

    Parameters
    ----------
    robot : RobotSpec
    sigma : array_like (n,)
        Joint-torque noise per joint, Nm (a residual's, fitted on contact-free recordings, or the
        table's sensor noise).
    push : float
        Nominal push, N (10 N: the middle of the simulator's sustained pushes, 4-16 N, and of its
        taps' peaks, 4-15 N, bounded by the real trials' peak torques; a harder push resolves more).
    coarsest : float, optional
        Largest spacing, m (default the table's ``surface_spacing``).
    finest : float
        Smallest spacing, m (5 mm: the collision meshes are convex hulls a few mm off the visual
        surface; finer points resolve nothing real).
    max_points : int
        Budget of candidates over the whole surface.
    hand : bool, optional
        Include the hand (default: the table's ``hand``).

    Returns
    -------
    dict
        {body: spacing in m}, every body of the surface.
    """
    sigma = np.asarray(sigma, dtype=np.float64).reshape(-1)
    coarsest = float(robot.surface_spacing if coarsest is None else coarsest)
    if sigma.size != robot.n_joints or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        raise ValueError(f"noise sigma must be {robot.n_joints} finite numbers > 0 Nm, got {sigma.tolist()}")
    if not (push > 0 and 0 < finest <= coarsest and max_points >= 1):
        raise ValueError(f"noise spacing needs push > 0 N, 0 < finest <= coarsest m and max_points >= 1, got "
                         f"push={push}, finest={finest}, coarsest={coarsest}, max_points={max_points}")
    reference = robot_surface(robot, spacing=coarsest, hand=hand)
    bodies, first = np.unique(reference.body, return_index=True)
    counts = np.bincount(reference.body)[bodies].astype(np.float64)
    quietest = np.minimum.accumulate(sigma)[reference.joint[first] - 1]
    wanted = np.clip(2.0 * quietest / push, finest, coarsest)

    def points(floor: float) -> float:  # candidates at a spacing s: about the reference count times (coarsest / s)^2
        return float(np.sum(counts * (coarsest / np.maximum(wanted, floor)) ** 2))

    floor = finest
    if points(floor) > max_points:
        low, high = finest, coarsest
        for _ in range(40):
            floor = 0.5 * (low + high)
            low, high = (floor, high) if points(floor) > max_points else (low, floor)
        floor = high
    return {int(b): float(max(w, floor)) for b, w in zip(bodies, wanted)}


_SPECS: dict[tuple, RobotSpec] = {}  # the robot behind a cache key (a RobotSpec holds dicts: not hashable)


def surface_hit(robot: RobotSpec, body: int, origin, direction, *,
                hand: bool | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Where a ray first enters a body's collision surface (the geometry `robot_surface` samples).

    Parameters
    ----------
    robot : RobotSpec
    body : int
        1..n a link, n + 1 the hand.
    origin, direction : array_like (3,)
        The ray's start (outside the body) and direction, in the frame of the joint that carries the body, m.
    hand : bool, optional
        Include the hand (default: the table's ``hand``).

    Returns
    -------
    (point, normal) or None
        The first point along the ray where it enters a face of the body (m, joint frame) and that face's
        unit inward normal; None when the ray misses the body.
    """
    key = (robot.name, robot.urdf, robot.joints)
    _SPECS[key] = robot
    patches, _ = _patches(key, robot.hand if hand is None else bool(hand))
    faces = [(triangles, outward) for b, _, triangles, outward in patches if b == body]
    if not faces:
        raise ValueError(f"no body {body} on {robot.name}'s surface")
    triangles = np.concatenate([t for t, _ in faces])
    outward = np.concatenate([n for _, n in faces])
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    if o.shape != (3,) or d.shape != (3,) or not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))) or not d.any():
        raise ValueError(f"a ray needs a finite origin and a finite nonzero direction, 3 numbers each, got "
                         f"{o.tolist()} and {d.tolist()}")
    d = d / np.linalg.norm(d)
    # Moller and Trumbore, "Fast, minimum storage ray-triangle intersection", 1997
    e1, e2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = np.cross(d, e2)
    det = np.sum(e1 * p, axis=1)
    inverse = 1.0 / np.where(np.abs(det) > 1e-15, det, np.inf)
    s = o - triangles[:, 0]
    u = np.sum(s * p, axis=1) * inverse
    q = np.cross(s, e1)
    v = (q @ d) * inverse
    t = np.sum(e2 * q, axis=1) * inverse
    entering = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (outward @ d < 0)
    if not entering.any():
        return None
    first = int(np.argmin(np.where(entering, t, np.inf)))
    return o + t[first] * d, -outward[first]


@lru_cache(maxsize=8)
def _patches(key: tuple, hand: bool) -> tuple[list[tuple[int, int, np.ndarray, np.ndarray]], str]:
    """The collision geometry of a robot (cache key as `_surface`'s): (patches, source)."""
    robot = _SPECS[key]
    try:
        patches = _mesh_patches(robot, hand)
    except (OSError, RuntimeError, ValueError, ImportError):
        patches = None
    if patches:
        return patches, "mesh"
    return _primitive_patches(robot, hand), "primitive"


@lru_cache(maxsize=16)
def _surface(key: tuple, default: float, per_body: tuple[tuple[int, float], ...], hand: bool) -> Surface:
    patches, source = _patches(key, hand)
    rng = np.random.default_rng(_SEED)
    body, joint, points, normals = [], [], [], []
    spacing = dict(per_body)
    for b, j, triangles, outward in patches:
        p, nrm = _sample(triangles, outward, spacing.get(b, default), rng)
        body.append(np.full(len(p), b))
        joint.append(np.full(len(p), j))
        points.append(p)
        normals.append(-nrm)
    out = Surface(body=np.concatenate(body), joint=np.concatenate(joint), points=np.concatenate(points),
                  normals=np.concatenate(normals), source=source)
    for array in (out.body, out.joint, out.points, out.normals):
        array.setflags(write=False)
    return out


# ------------------------------------------------------------------ meshes
def _mesh_patches(robot: RobotSpec, hand: bool) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """(body, joint, triangles (T, 3, 3) in the joint frame, outward normals (T, 3)) per collision object."""
    import pinocchio as pin

    urdf = robot.urdf_path()
    share = urdf.parents[[p.name for p in urdf.parents].index("example-robot-data") + 1] \
        if "example-robot-data" in [p.name for p in urdf.parents] else urdf.parent
    text = urdf.read_text()
    full = pin.buildModelFromXML(text.replace('type="continuous"', 'type="revolute"'))
    geom = pin.buildGeomFromUrdfString(full, text.replace('type="continuous"', 'type="revolute"'),
                                       pin.GeometryType.COLLISION, package_dirs=[str(share)])
    kept = {full.getJointId(name): j + 1 for j, name in enumerate(robot.joints) if full.existJointName(name)}
    if len(kept) != robot.n_joints:
        return []
    data = full.createData()
    pin.forwardKinematics(full, data, pin.neutral(full))
    patches = []
    for obj in geom.geometryObjects:
        carrier = obj.parentJoint
        while carrier and carrier not in kept:  # a locked joint (a finger) rides on its kept ancestor
            carrier = full.parents[carrier]
        if not carrier:
            continue  # the base does not move: a touch there reaches no joint
        joint = kept[carrier]
        frame = full.frames[obj.parentFrame]
        own_link = obj.parentJoint == carrier and full.frames[frame.parentFrame].type == pin.FrameType.JOINT
        body = joint if own_link or joint < robot.n_joints else robot.hand_link
        if body == robot.hand_link and not hand:
            continue
        placement = data.oMi[carrier].actInv(data.oMi[obj.parentJoint]) * obj.placement
        triangles = _triangles(obj.geometry)
        if triangles is None or not len(triangles):
            continue
        triangles = triangles @ placement.rotation.T + placement.translation
        patches.append((body, joint, triangles, _outward(triangles)))
    return patches


def _triangles(shape) -> np.ndarray | None:
    """Triangles (T, 3, 3) of a coal mesh or box in its own frame, or None for another shape."""
    if hasattr(shape, "num_tris"):
        vertices = np.asarray(shape.vertices(), dtype=np.float64)
        index = np.array([[shape.tri_indices(i)[k] for k in range(3)] for i in range(shape.num_tris)])
        return vertices[index]
    if hasattr(shape, "halfSide"):
        h = np.asarray(shape.halfSide, dtype=np.float64)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * h
        faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
        return np.array([corners[[a, b, c]] for a, b, c, d in faces] + [corners[[a, c, d]] for a, b, c, d in faces])
    return None


def _outward(triangles: np.ndarray) -> np.ndarray:
    """Unit normals of triangles, turned away from the object's centroid (collision meshes are convex)."""
    normal = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = normal / np.where(length > 0, length, 1.0)
    away = triangles.mean(axis=1) - triangles.reshape(-1, 3).mean(axis=0)
    return normal * np.where(np.sum(normal * away, axis=1, keepdims=True) < 0, -1.0, 1.0)


# --------------------------------------------------------------- primitive
def _primitive_patches(robot: RobotSpec, hand: bool) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """A closed-side cylinder around each body's joint z axis over its sites' heights (+-2 cm), as triangles."""
    from contactbench.data.sim.touches import OTHER_LINK_SITES

    n = robot.n_joints
    patches = []
    for body in range(1, n + (2 if hand else 1)):
        spec = robot.sites.get(body, OTHER_LINK_SITES)
        low, high = min(spec.heights) - 0.02, max(spec.heights) + 0.02
        angles = np.linspace(0.0, 2 * np.pi, 25)
        ring = np.column_stack([spec.radius * np.cos(angles), spec.radius * np.sin(angles)])
        triangles = []
        for (x0, y0), (x1, y1) in zip(ring[:-1], ring[1:]):
            a, b, c, d = (x0, y0, low), (x1, y1, low), (x1, y1, high), (x0, y0, high)
            triangles += [(a, b, c), (a, c, d)]
        triangles = np.asarray(triangles, dtype=np.float64)
        radial = triangles.mean(axis=1) * [1.0, 1.0, 0.0]
        patches.append((body, min(body, n), triangles, radial / np.linalg.norm(radial, axis=1, keepdims=True)))
    return patches


# ---------------------------------------------------------------- sampling
def _sample(triangles: np.ndarray, normals: np.ndarray, spacing: float,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points spread evenly over triangles: area-weighted random draws, one kept per spacing-sized cell."""
    area = 0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1)
    total = float(area.sum())
    count = max(1, int(np.ceil(_OVERSAMPLE * total / spacing**2)))
    pick = rng.choice(len(triangles), size=count, p=area / total)
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1.0
    u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
    t = triangles[pick]
    points = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    cells = np.floor(points / spacing).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    first = np.sort(first)
    return points[first], normals[pick[first]]
