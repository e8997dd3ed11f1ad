"""The profile pieces' bulk appends against the one-point rule they stand for."""

from __future__ import annotations

import numpy as np
import pytest

from automaton.states import Piece, State


def _one_by_one(start: Piece, xs, bs, ds, labels) -> Piece:
    p = Piece(start.state, list(start.xi), list(start.b), list(start.db), list(start.labels))
    for x, b, d, label in zip(xs, bs, ds, labels, strict=True):
        p.add(x, b, d, label)
    return p


@pytest.mark.parametrize("seed", range(40))
def test_add_all_equals_add_point_by_point(seed: int) -> None:
    """Random runs with merging points anywhere (the first against the piece's last
    sample, chains of near-duplicates, a merge at the end): the same samples, values
    and labels as :meth:`Piece.add` called per point."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 30))
    xs = np.sort(rng.uniform(0.0, 3.0, n))
    dup = rng.random(n) < 0.3  # a near-duplicate of its predecessor (within 1e-16 rel.)
    for i in range(1, n):
        if dup[i]:
            xs[i] = xs[i - 1] * (1 + float(rng.uniform(0, 4e-16)))
    xs, bs, ds = xs.tolist(), rng.random(n).tolist(), rng.normal(size=n).tolist()
    labels = [f"S{int(k)}" for k in rng.integers(0, 3, n)]
    start = Piece(State.FF)
    if seed % 2:  # a piece that already has samples, its last one at the first new point
        start = Piece(State.FF, [0.0, xs[0] * (1 - 1e-17)], [1.0, 1.0], [0.0, 0.0], ["A"])
    bulk = Piece(start.state, list(start.xi), list(start.b), list(start.db), list(start.labels))
    bulk.add_all(xs, bs, ds, labels)
    ref = _one_by_one(start, xs, bs, ds, labels)
    assert (bulk.xi, bulk.b, bulk.db, bulk.labels) == (ref.xi, ref.b, ref.db, ref.labels)


def test_extend_takes_arrays_and_grows_as_lists() -> None:
    """An empty piece takes an arc's sample arrays whole (no merges among them), reads
    like the point-by-point piece and grows by :meth:`Piece.add` into new arrays (the
    old ones, shared with a slice or a trace, unchanged); samples that merge go through
    :meth:`Piece.add` one by one."""
    xs = np.array([0.0, 0.5, 1.0])
    bs, ds = np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3])
    p = Piece(State.AF)
    p.extend(xs, bs, ds, "A")
    ref = _one_by_one(Piece(State.AF), xs.tolist(), bs.tolist(), ds.tolist(), ["A"] * 3)
    assert isinstance(p.xi, np.ndarray)
    assert (p.xi.tolist(), p.b.tolist(), p.db.tolist(), p.labels) == \
        (ref.xi, ref.b, ref.db, ref.labels)
    view = p.b
    for x, b, d, label in ((1.5, 4.0, 0.4, "B"), (1.5 * (1 + 1e-17), 5.0, 0.5, "C")):
        p.add(x, b, d, label)
        ref.add(x, b, d, label)
    assert (p.xi.tolist(), p.b.tolist(), p.db.tolist(), p.labels) == \
        (ref.xi, ref.b, ref.db, ref.labels)
    assert view.tolist() == bs.tolist()
    p.add_all([2.0], [6.0], [0.6], ["D"])
    ref.add_all([2.0], [6.0], [0.6], ["D"])
    assert (p.xi, p.b, p.db, p.labels) == (ref.xi, ref.b, ref.db, ref.labels)
    merged = Piece(State.AF)
    merged.extend(np.array([0.0, 1e-17, 1.0]), bs, ds, "A")
    assert merged.xi == [0.0, 1.0] and merged.b == [2.0, 3.0] and merged.labels == ["A"]
