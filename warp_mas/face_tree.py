"""A quadtree over the surface faces of each grid plane, flattened for stackless traversal.

Faces that share an orientation and a plane are grouped into squares of ``2**j`` faces
(``j = 0, 1, ...``); each square holding two or more surface faces is an internal node, each
face a leaf. The nodes of all planes are stored in one depth-first (pre-order) array: from node
``i``, ``i + 1`` is its first child and ``skip[i]`` the next node once its subtree is done, so a
kernel walks the forest with ``i = i + 1`` (descend) or ``i = skip[i]`` (accept or pass over),
with no stack. A node's emitted power is the sum of its faces' radiance (faces have area 1),
a prefix-sum over the faces in leaf order (``node_power``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class FaceTree:
    """Pre-order nodes: ``centre`` (area-weighted mean of the member face centres), ``anchor``
    (the member face centre nearest to it: where visibility is traced from, since the mean may
    lie under an object standing on the plane), ``normal``,
    ``radius`` (distance from ``centre`` to the farthest member face corner), ``leaf`` (face
    index, -1 for an internal node), ``skip``; ``leaf_lo``/``leaf_hi``: the node's faces as a
    range of ``order`` (the faces in leaf order)."""

    centre: np.ndarray
    anchor: np.ndarray
    normal: np.ndarray
    radius: np.ndarray
    leaf: np.ndarray
    skip: np.ndarray
    leaf_lo: np.ndarray
    leaf_hi: np.ndarray
    order: np.ndarray

    @property
    def count(self) -> int:
        return len(self.leaf)

    def node_power(self, radiance: np.ndarray) -> np.ndarray:
        """``(k, F, 3)`` face radiance -> ``(k, n_nodes, 3)`` summed over each node's faces."""
        ordered = radiance[:, self.order].astype(np.float64)
        cs = np.concatenate([np.zeros_like(ordered[:, :1]), np.cumsum(ordered, axis=1)], axis=1)
        return (cs[:, self.leaf_hi] - cs[:, self.leaf_lo]).astype(np.float32)

    def emission_centres(self, centres: np.ndarray, radiance: np.ndarray):
        """Where each node's light comes from, for ``(k, F, 3)`` face radiance: the
        power-weighted mean of its face centres (the geometric one where it emits nothing),
        a radius that bounds its faces around that point, and its brightest face's centre as
        the anchor that visibility is traced from. A bright spot in a node (the ceiling above
        a light) then stands where it is, not at the node's middle."""
        weight = radiance.sum(axis=(0, 2)).astype(np.float64)[self.order]
        pos = centres.astype(np.float64)[self.order]
        cw = np.concatenate([[0.0], np.cumsum(weight)])
        cx = np.concatenate([np.zeros((1, 3)), np.cumsum(weight[:, None] * pos, axis=0)])
        total = cw[self.leaf_hi] - cw[self.leaf_lo]
        has = total > 0
        centre = self.centre.astype(np.float64).copy()
        centre[has] = (cx[self.leaf_hi] - cx[self.leaf_lo])[has] / total[has, None]
        radius = self.radius + np.linalg.norm(centre - self.centre, axis=1)
        brightest = self.order[range_argmax(weight, self.leaf_lo, self.leaf_hi)]
        anchor = np.where(has[:, None], centres[brightest], self.anchor)
        return centre.astype(np.float32), radius.astype(np.float32), anchor.astype(np.float32)


def range_argmax(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Index of the largest of ``values[lo[i]:hi[i]]`` for every ``i`` (a sparse table)."""
    n = len(values)
    if n == 0:
        return np.zeros(len(lo), np.int64)
    table = [np.arange(n)]
    span = 1
    while 2 * span <= n:
        prev = table[-1]
        a, b = prev[: n - 2 * span + 1], prev[span: n - span + 1]
        table.append(np.where(values[b] > values[a], b, a))
        span *= 2
    length = np.maximum(hi - lo, 1)
    level = np.floor(np.log2(length)).astype(int)
    out = np.empty(len(lo), np.int64)
    for j in np.unique(level):
        pick = level == j
        a = table[j][lo[pick]]
        b = table[j][hi[pick] - (1 << j)]
        out[pick] = np.where(values[b] > values[a], b, a)
    return out


def build_face_tree(centres: np.ndarray, normals: np.ndarray) -> FaceTree:
    """Build the forest over faces given by their (lifted 3D) centres and axis normals."""
    centres = np.asarray(centres, np.float64)
    normals = np.asarray(normals, np.float64)
    axis = np.argmax(np.abs(normals), axis=1)
    sign = np.sign(normals[np.arange(len(normals)), axis]).astype(int) if len(normals) else np.zeros(0, int)
    nodes = {"centre": [], "anchor": [], "normal": [], "radius": [], "leaf": [], "skip": [], "lo": [], "hi": []}
    order: list[int] = []

    def emit(members: np.ndarray, uv: np.ndarray, normal: np.ndarray, size: int):
        index = len(nodes["leaf"])
        lo = len(order)
        c = centres[members].mean(axis=0)
        nodes["centre"].append(c)
        nodes["anchor"].append(centres[members[np.argmin(np.linalg.norm(centres[members] - c, axis=1))]])
        nodes["normal"].append(normal)
        nodes["skip"].append(-1)
        nodes["lo"].append(lo)
        nodes["hi"].append(-1)
        if len(members) == 1:
            nodes["leaf"].append(int(members[0]))
            nodes["radius"].append(np.sqrt(0.5))
            order.append(int(members[0]))
        else:
            nodes["leaf"].append(-1)
            nodes["radius"].append(float(np.max(np.linalg.norm(centres[members] - c, axis=1))) + np.sqrt(0.5))
            half = size // 2
            quad = (uv >= half).astype(int)
            key = quad[:, 0] * 2 + quad[:, 1]
            for q in range(4):
                pick = key == q
                if pick.any():
                    emit(members[pick], uv[pick] - half * quad[pick], normal, half)
        nodes["skip"][index] = len(nodes["leaf"])
        nodes["hi"][index] = len(order)

    for a in range(3):
        for s in (-1, 1):
            on = np.flatnonzero((axis == a) & (sign == s))
            if not len(on):
                continue
            tangent = [t for t in range(3) if t != a]
            plane = np.round(centres[on, a] * 2).astype(np.int64)
            for value in np.unique(plane):
                members = on[plane == value]
                uv = np.floor(centres[members][:, tangent]).astype(np.int64)
                uv -= uv.min(axis=0)
                size = 1
                while size <= int(uv.max(initial=0)):
                    size *= 2
                normal = np.zeros(3)
                normal[a] = s
                emit(members, uv, normal, size)
    return FaceTree(centre=np.array(nodes["centre"], np.float32).reshape(-1, 3),
                    anchor=np.array(nodes["anchor"], np.float32).reshape(-1, 3),
                    normal=np.array(nodes["normal"], np.float32).reshape(-1, 3),
                    radius=np.array(nodes["radius"], np.float32), leaf=np.array(nodes["leaf"], np.int32),
                    skip=np.array(nodes["skip"], np.int32), leaf_lo=np.array(nodes["lo"], np.int64),
                    leaf_hi=np.array(nodes["hi"], np.int64), order=np.array(order, np.int64))
