"""A fitted forest's trees packed into flat arrays, and a compiled walk of them that gives scikit-learn's bits.

Why: the 64 trees of the shipped model hold ~285k nodes; scikit-learn stores each in a 64-byte record plus its
class values, ~22 MB that the rest of a detection pushes out of the 2 MB caches, and its per-tree ``predict`` is a
Python call with checks (64 per request) that holds the GIL. Measured on 100 candidates, 64 trees: 1.6 ms with the
nodes in cache, 2.1–3.7 ms inside a detection. Here a node is one 16-byte record (feature with where a missing
value goes, threshold, children) and the leaves' weighted class values sit in their own array; one kernel walks
every tree for a block of rows without the GIL, and blocks of rows run side by side (:mod:`app.core.parallel`).

The walk compares as scikit-learn does: a float32 feature value ``x`` goes left when ``x <= t`` for the tree's
float64 threshold ``t``. Thresholds are stored as the largest float32 ``t32 <= t``, and for every float32 ``x``
``x <= t`` exactly when ``x <= t32``; a NaN goes where the node's ``missing_go_to_left`` says. Class values are
``w_t · p_t`` and are summed in tree order from zero, the products and sums :meth:`predict_proba` of the forest
computes, so the probabilities are the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.tree import DecisionTreeClassifier

from app.core import parallel
from app.core.compiled import jit

#: Rows per task of the walk.
_BLOCK_ROWS = 50


def float32_at_most(values: NDArray[np.float64]) -> NDArray[np.float32]:
    """The largest float32 not above each value."""
    nearest = values.astype(np.float32)
    above = nearest.astype(np.float64) > values
    nearest[above] = np.nextafter(nearest[above], np.float32(-np.inf))
    return nearest


#: Set in a node's feature word when a missing (NaN) value goes left.
MISSING_LEFT = 1 << 30
_FEATURE_BITS = MISSING_LEFT - 1


@dataclass(frozen=True, eq=False)
class PackedForest:
    """Every tree's nodes in one (N, 4) int32 array — one 16-byte record per node, so a step of the walk touches
    one cache line — with the trees' roots in ``roots``.

    A split node holds (feature | ``MISSING_LEFT`` when a NaN goes left, the threshold's float32 bits, left child,
    right child); a leaf holds (−1, 0, its row of ``leaf_value``, 0).

    Attributes:
        nodes: (N, 4) int32 node records (children are indices into ``nodes``).
        leaf_value: (L, n_classes) float64 each leaf's tree weight × its class fractions.
        roots: (T,) int32 the root of each tree with a non-zero weight, in forest order.
    """

    nodes: NDArray[np.int32]
    leaf_value: NDArray[np.float64]
    roots: NDArray[np.int32]

    @classmethod
    def pack(
        cls, trees: Sequence[DecisionTreeClassifier], weights: NDArray[np.float64], n_classes: int
    ) -> PackedForest:
        """Pack fitted classification trees with their vote weights (trees of weight 0 are left out)."""
        used = [(float(w), tree.tree_) for w, tree in zip(weights, trees, strict=True) if w > 0]
        offsets = np.cumsum([0] + [t.node_count for _, t in used])
        if offsets[-1] >= MISSING_LEFT:
            raise ValueError(f"{offsets[-1]} nodes are more than a packed forest holds")
        records, values = [], []
        leaves_before = 0
        for (weight, tree), offset in zip(used, offsets, strict=False):
            leaf = tree.children_left < 0
            record = np.zeros((tree.node_count, 4), dtype=np.int32)
            record[:, 0] = np.where(leaf, -1, tree.feature | np.where(tree.missing_go_to_left, MISSING_LEFT, 0))
            record[:, 1] = np.where(leaf, 0, float32_at_most(tree.threshold)).astype(np.float32).view(np.int32)
            record[:, 2] = np.where(leaf, leaves_before + np.cumsum(leaf) - 1, tree.children_left + offset)
            record[:, 3] = np.where(leaf, 0, tree.children_right + offset)
            records.append(record)
            # As the forest does: weight × the tree's leaf values (class fractions), a product per value.
            values.append(weight * tree.value.reshape(tree.node_count, -1)[leaf, :n_classes])
            leaves_before += int(leaf.sum())
        return cls(
            nodes=np.concatenate(records),
            leaf_value=np.ascontiguousarray(np.concatenate(values)),
            roots=offsets[:-1].astype(np.int32),
        )

    def predict_proba(self, rows: NDArray[np.float32]) -> NDArray[np.float64]:
        """Σ_t w_t · p_t(x) (n, n_classes) for C-contiguous float32 rows (n, n_features)."""
        n = rows.shape[0]
        out = np.empty((n, self.leaf_value.shape[1]))
        thresholds = self.nodes.view(np.float32)
        blocks = math.ceil(n / _BLOCK_ROWS)
        parallel.for_each(
            lambda b: _walk(
                rows[b * _BLOCK_ROWS : (b + 1) * _BLOCK_ROWS],
                self.nodes,
                thresholds,
                self.leaf_value,
                self.roots,
                out[b * _BLOCK_ROWS : (b + 1) * _BLOCK_ROWS],
            ),
            blocks,
        )
        return out


#: Rows walked down a tree together: their independent chains of node loads overlap in the CPU (measured on 100
#: rows, 64 trees, one thread: 1.8 ms a row at a time, 0.8 ms eight at a time; 4 and 16 were no better).
_LANES = 8


@jit
def _walk(
    rows: NDArray[np.float32],
    nodes: NDArray[np.int32],
    thresholds: NDArray[np.float32],
    leaf_value: NDArray[np.float64],
    roots: NDArray[np.int32],
    out: NDArray[np.float64],
) -> None:
    """out[i] = Σ_t leaf_value[leaf of row i in tree t], tree by tree for all rows (a tree's upper nodes then
    stay in cache from one row to the next), each row's sum in tree order."""
    n_rows, n_classes = rows.shape[0], leaf_value.shape[1]
    for i in range(n_rows):
        for c in range(n_classes):
            out[i, c] = 0.0
    lane_node = np.empty(_LANES, np.int64)
    for root in roots:
        for first in range(0, n_rows, _LANES):
            lanes = min(_LANES, n_rows - first)
            for k in range(lanes):
                lane_node[k] = root
            walking = lanes
            while walking > 0:
                walking = 0
                for k in range(lanes):
                    node = lane_node[k]
                    word = nodes[node, 0]
                    if word < 0:
                        continue
                    walking += 1
                    x = rows[first + k, word & _FEATURE_BITS]
                    if math.isnan(x):
                        lane_node[k] = nodes[node, 2] if word & MISSING_LEFT else nodes[node, 3]
                    elif x <= thresholds[node, 1]:
                        lane_node[k] = nodes[node, 2]
                    else:
                        lane_node[k] = nodes[node, 3]
            for k in range(lanes):
                leaf = nodes[lane_node[k], 2]
                for c in range(n_classes):
                    out[first + k, c] += leaf_value[leaf, c]
