"""ins.buffers.enlarged: room for more rows, the rows kept, in place when it can be."""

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
