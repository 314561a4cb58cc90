"""``street_sim``'s object points (its ``object_points`` option): every object of a street a surface of its class
(:mod:`bench.data.shapes`), seen from each scan.

An object's footprint comes from its world samples (their centre on the ground, their long axis, their length and
heights); its surface is drawn once per street, so that both scans of a pair see the same object. From a scan
(:meth:`StreetPoints.seen`): the surface points within range and the vertical field of view, facing the sensor
(the far side of a box or a trunk hides behind itself; walls and plates are seen from both faces), not behind a
nearer occluding surface along their ray (:func:`bench.data.street_profiles.ray_hidden`, the occluding classes
:data:`bench.data.street_profiles.OCCLUDERS`), thinned to what an HDL-64 returns at that range (about
``1e5 / d^2`` points per square metre of surface), with range noise along the ray (2 cm; 5 cm in leaves), then
sub-sampled to ``n`` and centred on their mean: the object's frame, in the scan's axes, as a real cluster's
points around its centroid. An object the surface model hides entirely (the world's samples still see it) keeps
its facing points unoccluded.

Everything draws from the street's own generator (seeded per street and per scan), never from the simulator's:
the pairs, their centroids and their classes are the same with object points on and off.
"""
from __future__ import annotations

import math

import numpy as np

from .object_points import sample_object_points
from .objects import LABEL_IDS, LABEL_NAMES
from .shapes import Footprint, Shape, make_shape
from .street_profiles import OCCLUDERS, ray_hidden
from .street_world import World

#: points per square metre of surface an HDL-64 returns at 1 m (about 0.08 x 0.4 deg per return)
DENSITY_1M = 1.0e5
RANGE_NOISE_M = {"vegetation": 0.05}


def footprints(world: World) -> list[Footprint]:
    """Each object's footprint from its samples: centre and long axis (principal direction) on the ground,
    length along it, heights (ground: 0.3 m below the lowest sample of a vertical extent, the road's 0 for a
    sample row)."""
    O = len(world.classes)
    own, s = world.owner, world.samples
    cnt = np.maximum(np.bincount(own, minlength=O), 1)
    mean = np.stack([np.bincount(own, s[:, k], O) for k in range(2)], 1) / cnt[:, None]
    d = s[:, :2] - mean[own]
    cxx, cyy, cxy = (np.bincount(own, a * b, O) for a, b in ((d[:, 0], d[:, 0]), (d[:, 1], d[:, 1]), (d[:, 0], d[:, 1])))
    ang = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    u = np.stack([np.cos(ang), np.sin(ang)], 1)
    along = np.zeros(O)
    np.maximum.at(along, own, np.abs((d * u[own]).sum(1)))
    lo, hi = np.full(O, np.inf), np.full(O, -np.inf)
    np.minimum.at(lo, own, s[:, 2])
    np.maximum.at(hi, own, s[:, 2])
    ground = np.where(hi - lo > 0.2, lo - 0.3, 0.0)
    return [Footprint(mean[k], u[k], float(2 * along[k]), float(ground[k]), float(hi[k])) for k in range(O)]


class StreetPoints:
    """The object points of one street's objects as its scans see them (see the module docstring)."""

    def __init__(self, world: World, n: int, seed: tuple[int, ...], range_m: float = 50.0,
                 fov_deg: tuple[float, float] = (-24.8, 2.0)):
        self.world, self.n, self.seed, self.range_m = world, int(n), tuple(int(v) for v in seed), float(range_m)
        self.fov = tuple(math.radians(v) for v in fov_deg)
        self.foot = footprints(world)
        self._shapes: dict[int, Shape] = {}

    def shape(self, k: int) -> Shape:
        if k not in self._shapes:  # drawn once per object, from its own generator
            self._shapes[k] = make_shape(LABEL_NAMES[int(self.world.classes[k])], self.foot[k],
                                         np.random.default_rng([*self.seed, 1, k]))
        return self._shapes[k]

    def seen(self, owners: np.ndarray, frame: int) -> np.ndarray:
        """``(K, n, 3)`` float32: the points scan ``frame`` sees of objects ``owners (K,)`` (world object indices),
        each relative to their mean, in the sensor's axes."""
        rng = np.random.default_rng([*self.seed, 2, int(frame)])
        T = self.world.poses[frame]
        centre = np.stack([f.centre for f in self.foot])
        near = np.flatnonzero(np.linalg.norm(centre - T[:2, 3], axis=1) <= self.range_m + 40.0)
        near = np.union1d(near, owners)
        parts = [self.shape(int(k)) for k in near]
        pts = np.concatenate([p.points for p in parts])
        nrm = np.concatenate([p.normals for p in parts])
        two = np.concatenate([np.full(len(p.points), p.two_sided) for p in parts])
        own = np.repeat(near, [len(p.points) for p in parts])
        local = (pts - T[:3, 3]) @ T[:3, :3]
        n_local = nrm @ T[:3, :3]
        d = np.linalg.norm(local[:, :2], axis=1)
        elev = np.arctan2(local[:, 2], np.maximum(d, 1e-6))
        facing = two | ((n_local * -local).sum(1) > 0)
        inview = facing & (d <= self.range_m) & (elev >= self.fov[0]) & (elev <= self.fov[1])
        idx = np.flatnonzero(inview)
        occluding = np.isin(self.world.classes[own[idx]], [LABEL_IDS[c] for c in OCCLUDERS])
        az = np.arctan2(local[idx, 1], local[idx, 0])
        hidden = ray_hidden(az, d[idx], local[idx, 2] / np.maximum(d[idx], 1e-6), occluding, 0.5, 0.5)
        visible = np.zeros(len(own), bool)
        visible[idx[~hidden]] = True
        out_pts, cluster = [], []
        for c, k in enumerate(owners):
            mine = own == k
            sel = np.flatnonzero(mine & visible)
            if sel.size == 0:
                sel = np.flatnonzero(mine & facing)
            if sel.size == 0:
                sel = np.flatnonzero(mine)
            shape = self._shapes[int(k)]
            dist = max(float(np.median(d[sel])), 1.0)
            returns = shape.area * sel.size / max(1, mine.sum()) * DENSITY_1M / dist ** 2
            sel = rng.permutation(sel)[: max(1, min(sel.size, int(returns)))]
            p = local[sel]
            ray = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-6)
            sigma = RANGE_NOISE_M.get(LABEL_NAMES[int(self.world.classes[k])], 0.02)
            out_pts.append(p + rng.normal(0, sigma, (len(p), 1)) * ray)
            cluster.append(np.full(len(p), c))
        if not out_pts:
            return np.zeros((0, self.n, 3), np.float32)
        allp, lab = np.concatenate(out_pts), np.concatenate(cluster)
        means = np.stack([allp[lab == c].mean(0) for c in range(len(owners))])
        return sample_object_points(allp, lab, means, self.n, seed=int(rng.integers(2 ** 31)))
