"""Partitioned adjacency of a skeleton graph (ST-GCN's spatial configuration partitioning).

Yan et al. (AAAI 2018) split each joint's 1-hop neighbourhood into three subsets, each with its own
weights: the root itself, the neighbours closer to the body centre (centripetal) and those farther
from it (centrifugal). That lets a graph convolution tell "towards the body" from "towards the
extremities" without learning a full V x V matrix.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from hatp.recognition.layouts import Layout


def adjacency(layout: Layout) -> NDArray[np.float64]:
    """Symmetric 0/1 adjacency matrix ``(V, V)`` of the bones, without self-loops."""
    a = np.zeros((layout.num_joints, layout.num_joints))
    for i, j in layout.bones:
        a[i, j] = a[j, i] = 1.0
    return a


def centre_distance(layout: Layout) -> NDArray[np.int64]:
    """Hop distance of every joint to the nearest centre joint."""
    dist = np.full(layout.num_joints, -1, dtype=np.int64)
    queue = deque(layout.centre)
    dist[list(layout.centre)] = 0
    neighbours = layout.neighbours()
    while queue:
        v = queue.popleft()
        for w in neighbours[v]:
            if dist[w] < 0:
                dist[w] = dist[v] + 1
                queue.append(w)
    return dist


def spatial_partition(layout: Layout) -> NDArray[np.float32]:
    """The three-subset partitioned adjacency ``(3, V, V)``: root, centripetal, centrifugal.

    Entry ``[k, i, j]`` weighs joint ``j``'s features in joint ``i``'s output. Each neighbourhood is
    normalised by its size (self-loop included) so joints with many bones do not dominate.
    """
    v = layout.num_joints
    a = adjacency(layout) + np.eye(v)
    norm = a / a.sum(axis=1, keepdims=True)
    dist = centre_distance(layout)
    closer = dist[None, :] < dist[:, None]
    farther = dist[None, :] > dist[:, None]
    same = ~closer & ~farther
    parts = np.stack([norm * same, norm * closer, norm * farther])
    return parts.astype(np.float32)
