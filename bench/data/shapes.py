"""Surface shapes of the object classes (metres), for simulated object points.

A shape is candidate surface points ``(S, 3)`` with outward normals ``(S, 3)`` and its surface area, drawn once
per object (so that both scans of a pair see the same object). Per class, from an object's footprint (its
centre, its long axis ``u`` on the ground, its length along ``u``, the ground height and its top):

* car, truck, other-vehicle: a box (four sides and the roof) above wheel height;
* building: a facade, a vertical wall along ``u`` with window bays set back into it; fence: a low wall;
* pole and trunk: vertical cylinders (a trunk thicker, leaning a little);
* traffic-sign: a plate facing along ``u`` (the road), above its post;
* vegetation: a lumpy ellipsoid of leaves, points on its skin and a little inside it.

:func:`prior_footprint` draws a footprint of a class for objects that have none of their own (the synthetic
set's nodes). Walls and plates are seen from both faces (``two_sided``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: classes whose shape is a thin surface seen from either face
TWO_SIDED = frozenset({"building", "fence", "traffic-sign"})
#: (width, height) of the vehicle boxes, metres
VEHICLE = {"car": (1.8, 1.5), "truck": (2.5, 3.2), "other-vehicle": (2.3, 2.6)}
#: the least length along ``u`` of a class (a footprint shorter than this is stretched)
MIN_LENGTH = {"car": 3.8, "truck": 7.0, "other-vehicle": 5.0, "building": 8.0, "fence": 3.0, "vegetation": 1.5}


@dataclass(frozen=True)
class Footprint:
    """Where an object stands: ``centre (2,)`` on the ground plane, unit long axis ``u (2,)``, ``length`` along
    it, ``ground`` and ``top`` heights (z)."""

    centre: np.ndarray
    u: np.ndarray
    length: float
    ground: float
    top: float


@dataclass(frozen=True)
class Shape:
    points: np.ndarray
    normals: np.ndarray
    area: float
    two_sided: bool


def _frame(fp: Footprint) -> tuple[np.ndarray, np.ndarray]:
    u = np.array([fp.u[0], fp.u[1], 0.0])
    v = np.array([-fp.u[1], fp.u[0], 0.0])
    return u, v


def _count(area: float, per_m2: float, lo: int = 48, hi: int = 320) -> int:
    return int(np.clip(round(area * per_m2), lo, hi))


def _box(rng, fp: Footprint, L: float, W: float, z0: float, H: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Four sides and the roof of a box centred on the footprint."""
    u, v = _frame(fp)
    # (area, outward normal, the axis along the face, the face's offset from the centre, its span along that axis)
    faces = [(W * H, u, v, L / 2, W), (W * H, -u, v, L / 2, W), (L * H, v, u, W / 2, L),
             (L * H, -v, u, W / 2, L), (L * W, np.array([0, 0, 1.0]), u, None, L)]
    area = sum(f[0] for f in faces)
    n = _count(area, 8.0)
    which = rng.choice(len(faces), n, p=np.array([f[0] for f in faces]) / area)
    c = np.array([fp.centre[0], fp.centre[1], z0])
    pts, nrm = np.zeros((n, 3)), np.zeros((n, 3))
    for k, (_, normal, along, half, span) in enumerate(faces):
        sel = np.flatnonzero(which == k)
        s = rng.uniform(-span / 2, span / 2, sel.size)
        if half is None:  # the roof: along u and v
            t = rng.uniform(-W / 2, W / 2, sel.size)
            pts[sel] = c + s[:, None] * u + t[:, None] * v + np.array([0, 0, H])
        else:
            z = rng.uniform(0, H, sel.size)
            pts[sel] = c + half * normal + s[:, None] * along + z[:, None] * np.array([0, 0, 1.0])
        nrm[sel] = normal
    return pts, nrm, area


def _wall(rng, fp: Footprint, L: float, z0: float, H: float, bays: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """A vertical wall along ``u``; a facade's window bays (every ~3 m, 1.2 m wide, on every ~3 m storey above
    the first) are set back 0.25 m."""
    u, v = _frame(fp)
    area = L * H
    n = _count(area, 4.0, hi=400)
    s = rng.uniform(-L / 2, L / 2, n)
    z = rng.uniform(0, H, n)
    depth = np.zeros(n)
    if bays:
        win = (np.abs(((s + L / 2) % 3.0) - 1.5) < 0.6) & (z > 3.0) & (np.abs((z % 3.0) - 1.6) < 0.7)
        depth[win] = 0.25
    pts = (np.array([fp.centre[0], fp.centre[1], z0]) + s[:, None] * u + z[:, None] * np.array([0, 0, 1.0])
           - depth[:, None] * v)
    return pts, np.repeat(v[None], n, 0), area


def _cylinder(rng, fp: Footprint, r: float, z0: float, H: float, lean: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    area = 2 * math.pi * r * H
    n = _count(area, 40.0, lo=32, hi=160)
    a = rng.uniform(0, 2 * math.pi, n)
    z = rng.uniform(0, H, n)
    tilt = lean * rng.normal(size=2)  # a trunk's lean: metres of offset at the top
    radial = np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1)
    axis = np.stack([fp.centre[0] + tilt[0] * z / H, fp.centre[1] + tilt[1] * z / H, z0 + z], 1)
    return axis + r * radial, radial, area


def _plate(rng, fp: Footprint, size: float, z_mid: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A square plate facing along ``u`` (the traffic it signs to)."""
    u, v = _frame(fp)
    n = 64
    s, z = rng.uniform(-size / 2, size / 2, (2, n))
    pts = np.array([fp.centre[0], fp.centre[1], z_mid]) + s[:, None] * v + z[:, None] * np.array([0, 0, 1.0])
    return pts, np.repeat(u[None], n, 0), size * size


def _blob(rng, fp: Footprint, a: float, b: float, c: float, z_mid: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A lumpy ellipsoid: radius modulated by three random lobes (+-20 %), points at 75-100 % of it."""
    u, v = _frame(fp)
    area = 4 * math.pi * ((a * b) ** 1.6 + (a * c) ** 1.6 + (b * c) ** 1.6) ** (1 / 1.6) / 3 ** (1 / 1.6)
    n = _count(area, 6.0, hi=320)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    lobes = rng.normal(size=(3, 3))
    lobes /= np.linalg.norm(lobes, axis=1, keepdims=True)
    r = 1.0 + 0.2 * np.cos(3.0 * d @ lobes.T + rng.uniform(0, 2 * math.pi, 3)).mean(1)
    r = r * rng.uniform(0.75, 1.0, n)
    local = d * r[:, None] * np.array([a, b, c])
    pts = np.array([fp.centre[0], fp.centre[1], z_mid]) + local[:, :1] * u + local[:, 1:2] * v + local[:, 2:] * np.array([0, 0, 1.0])
    nrm = d[:, :1] * u + d[:, 1:2] * v + d[:, 2:] * np.array([0, 0, 1.0])
    return pts, nrm, area


def make_shape(cls: str, fp: Footprint, rng: np.random.Generator) -> Shape:
    """The surface of an object of class ``cls`` (a SemanticKITTI name) standing on ``fp``."""
    L = max(fp.length, MIN_LENGTH.get(cls, 0.0))
    height = fp.top - fp.ground
    if cls in VEHICLE:
        W, H = VEHICLE[cls]
        W, H = W * rng.uniform(0.9, 1.1), max(H * rng.uniform(0.9, 1.1), height)
        pts, nrm, area = _box(rng, fp, L * rng.uniform(0.95, 1.05), W, fp.ground + 0.25, H - 0.25)
    elif cls == "building":
        pts, nrm, area = _wall(rng, fp, L, fp.ground, max(height, rng.uniform(6.0, 12.0)), bays=True)
    elif cls == "fence":
        pts, nrm, area = _wall(rng, fp, L, fp.ground, max(height, rng.uniform(0.9, 1.8)), bays=False)
    elif cls == "pole":
        pts, nrm, area = _cylinder(rng, fp, rng.uniform(0.05, 0.1), fp.ground, max(height, rng.uniform(4.0, 7.0)))
    elif cls == "trunk":
        pts, nrm, area = _cylinder(rng, fp, rng.uniform(0.12, 0.3), fp.ground, max(height, rng.uniform(1.5, 3.0)), 0.15)
    elif cls == "traffic-sign":
        pts, nrm, area = _plate(rng, fp, rng.uniform(0.5, 0.8), max(fp.top, fp.ground + 2.0))
    elif cls == "vegetation":
        a = max(L / 2, rng.uniform(0.8, 2.0))
        c = max(height / 2, rng.uniform(0.8, 1.8))
        pts, nrm, area = _blob(rng, fp, a, rng.uniform(0.7, 1.0) * a, c, fp.ground + max(height / 2, c))
    else:
        raise ValueError(f"no shape for class {cls!r}")
    return Shape(pts, nrm, float(area), cls in TWO_SIDED)


def prior_footprint(cls: str, rng: np.random.Generator) -> Footprint:
    """A footprint of class ``cls`` at the origin with a random long axis (ground at 0), for objects that have
    no footprint of their own."""
    a = rng.uniform(0, 2 * math.pi)
    length = {"car": 4.3, "truck": 8.5, "other-vehicle": 6.5, "building": rng.uniform(10, 30), "fence": rng.uniform(4, 12),
              "vegetation": rng.uniform(2, 6)}.get(cls, 0.0)
    top = {"car": 1.5, "truck": 3.2, "other-vehicle": 2.6, "building": rng.uniform(6, 12), "fence": 1.2,
           "vegetation": rng.uniform(2, 5), "pole": rng.uniform(4, 7), "trunk": rng.uniform(1.5, 3.0),
           "traffic-sign": 2.3}.get(cls, 1.0)
    return Footprint(np.zeros(2), np.array([math.cos(a), math.sin(a)]), float(length), 0.0, float(top))
