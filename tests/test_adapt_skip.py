"""The shortcuts of the 2-D adaptation: ``adapt.may_change`` (an adaptation skipped when the
marks cannot change the tree, with the sibling groups found unmergeable) and the dense leaf map
of ``adapt.locate`` give the same trees and leaves as the full paths, on random quadtrees."""

from __future__ import annotations

import numpy as np
import pytest

from dgseg.dg import adapt as A


def random_tree(rng: np.random.Generator, n0: tuple[int, ...], rounds: int, top: int) -> A.Tree:
    t = A.uniform_tree(n0)
    for _ in range(rounds):
        t = A.adapt_tree(t, rng.integers(-1, 2, t.n), top, balanced=len(n0) == 2)
    return t


@pytest.mark.parametrize("seed", range(12))
def test_dense_locate_matches_the_morton_bisection(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    n0 = (3, 2) if seed % 2 else (5,)
    t = random_tree(rng, n0, 4, 4)
    lv = rng.integers(0, 6, 400)
    ix = np.column_stack([rng.integers(-1, (n << lv) + 1) for n in n0])
    dense = A.locate(t, lv, ix)
    A._LEAF_KEYS.pop(t, None)
    monkeypatch.setattr(A, "_DENSE_CELLS", 0)  # force the sorted Morton keys
    assert np.array_equal(dense, A.locate(t, lv, ix))
    assert np.any(dense == -1) and np.any(dense >= 0)  # both kinds of query were asked


def test_may_change_is_false_only_when_the_tree_stays():
    """Random marks that coarsen here and there (+1 only where nothing can be refined): where
    ``may_change`` says no, ``adapt_tree`` returns the same leaves, with and without the groups
    an adaptation of the same tree found unmergeable; every kind of answer occurs."""
    seen = {"skip": 0, "blocked_skip": 0, "changed": 0}
    for seed in range(30):
        rng = np.random.default_rng(100 + seed)
        top = 3
        t = random_tree(rng, (4, 3), 5, top)
        blocked = None
        for _ in range(8):
            q = rng.uniform(0.0, 0.9)
            marks = np.where(rng.random(t.n) < q, -1, 0)
            marks[(t.level == top) & (rng.random(t.n) < 0.3)] = 1  # no-op refinements
            new = A.adapt_tree(t, marks, top)
            same = new.same_as(t)
            if not A.may_change(t, marks, top):
                assert same
                seen["skip"] += 1
            elif blocked is not None and not A.may_change(t, marks, top, blocked):
                assert same
                seen["blocked_skip"] += 1
            if same:  # nothing can be refined here: these groups cannot merge on this tree
                groups = A.coarsen_groups(t, marks)
                blocked = groups if blocked is None else np.union1d(blocked, groups)
                assert not A.may_change(t, marks, top, blocked)
            else:
                seen["changed"] += 1
                t, blocked = new, None
    assert min(seen.values()) > 0, seen


def test_coarsen_groups_are_the_complete_marked_sibling_groups():
    t = A.adapt_tree(A.uniform_tree((2, 1)), np.array([1, 0]), 2)  # 4 children + 1 coarse
    marks = np.full(t.n, -1)
    assert A.coarsen_groups(t, marks).size == 1  # one group of four, the coarse leaf has none
    marks[np.nonzero(t.level == 1)[0][0]] = 0
    assert A.coarsen_groups(t, marks).size == 0  # an incomplete group
