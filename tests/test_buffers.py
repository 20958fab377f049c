"""ins.buffers: room for more rows (enlarged), the rows kept, in place when it can be; rows
moved to the front (shift_front)."""

from __future__ import annotations

import numpy as np

from ins.buffers import enlarged


def test_enlarged_keeps_the_rows_when_nothing_else_holds_it():
    cols = {"pos": np.empty((4, 3))}
    cols["pos"][:] = np.arange(12.0).reshape(4, 3)
    grown = enlarged(cols.pop("pos"), 10, 4)  # as the stitcher and the track builder do
    assert grown.shape == (10, 3) and grown.flags.owndata
    assert grown[:4].tolist() == np.arange(12.0).reshape(4, 3).tolist()
    grown[9] = 1.0  # the room is the array's own


def test_enlarged_copies_when_a_view_lives_and_the_view_stays_valid():
    a = np.empty((4, 3))
    a[:] = np.arange(12.0).reshape(4, 3)
    view = a[:2]
    grown = enlarged(a, 20, 3)
    assert grown is not a and grown.shape == (20, 3)
    assert grown[:3].tolist() == a[:3].tolist() and view.tolist() == a[:2].tolist()
    flags = enlarged(np.array([True, False, True]), 5, 3)
    assert flags.dtype == bool and flags[:3].tolist() == [True, False, True]


def test_a_row_buffer_grows_in_place_and_a_view_held_keeps_its_rows():
    from ins.buffers import RowBuffer

    b = RowBuffer(3, capacity=4)
    for i in range(20):
        b.append(np.full((3, 3), float(i)))
    held = b.view()
    for i in range(20, 60):
        b.append(np.full((3, 3), float(i)))
    assert (b.view()[::3, 0] == np.arange(60)).all()
    assert (held[::3, 0] == np.arange(20)).all()  # grown by a copy while a view lived


def test_shift_front_moves_the_rows_as_a_copy_would_for_every_split():
    from ins.buffers import shift_front

    rng = np.random.default_rng(7)
    for shape in ((40, 3), (40,)):
        ref = rng.standard_normal(shape)
        for n in range(41):
            for k in range(n + 1):
                a = ref.copy()
                shift_front(a, k, n)
                assert np.array_equal(a[: n - k], ref[k:n]), (n, k)  # the kept rows, moved
                assert np.array_equal(a[n:], ref[n:])  # the rows past n untouched


def test_a_row_buffer_drops_its_front_and_keeps_appending():
    from ins.buffers import RowBuffer

    b = RowBuffer(2, capacity=16)
    b.append(np.arange(24.0).reshape(12, 2))
    b.drop_front(5)
    assert b.n == 7 and b.view()[:, 0].tolist() == list(range(10, 24, 2))
    b.append(np.full((3, 2), -1.0))
    assert b.view()[7:, 1].tolist() == [-1.0] * 3
