"""The stop/go button: exact-to-the-sample din marks, GPIO edges with debounce."""

from __future__ import annotations

import glob

import numpy as np
import pytest
from gpiod import EdgeEvent

from hal.button import ButtonLogic, DinButton, GpioButton
from hal.clocksync import ClockSync
from hal.config import ButtonConfig
from hal.frames import FrameBlock

R, F = EdgeEvent.Type.RISING_EDGE.value, EdgeEvent.Type.FALLING_EDGE.value


def block(din, start=0):
    n = len(din)
    return FrameBlock(
        np.arange(start, start + n, dtype=np.int64),
        np.zeros(n),
        np.zeros((n, 6), np.int32),
        np.asarray(din, np.uint16),
    )


def test_level_switch_marks_on_the_exact_sample_across_blocks():
    b = DinButton(ButtonConfig(mode="level", initial="moving"))
    din = np.zeros(100, int)
    din[37:80] = 1  # switch closed on sample 37 = stopped
    marks = b.process(block(din[:50])) + b.process(block(din[50:], start=50))
    assert [(m.kind, m.counter) for m in marks] == [("stop", 37), ("go", 80)]


def test_an_edge_on_the_first_sample_after_quiet_blocks_is_marked_there():
    # quiet reads take the short way (nothing changed); the edges between reads stand
    b = DinButton(ButtonConfig(mode="level", initial="moving"))
    levels = [0, 0, 1, 1, 1, 0, 0, 1]  # one level per read of 20 samples
    marks = [m for k, v in enumerate(levels) for m in b.process(block([v] * 20, 20 * k))]
    assert [(m.kind, m.counter) for m in marks] == [("stop", 40), ("go", 100), ("stop", 140)]
    other = DinButton(ButtonConfig(mode="level", initial="moving", din_bit=0))
    assert other.process(block([2] * 20)) + other.process(block([0] * 20, 20)) == []  # bit 1


def test_toggle_push_button_alternates_on_press_only():
    b = DinButton(ButtonConfig(mode="toggle", initial="stopped", din_bit=2))
    din = np.zeros(60, int)
    for a in (10, 30, 50):
        din[a : a + 5] = 4
    marks = b.process(block(din))
    assert [(m.kind, m.counter) for m in marks] == [("go", 10), ("stop", 30), ("go", 50)]


def test_two_buttons_and_active_low():
    cfg = ButtonConfig(mode="two-button", din_bit=0, din_bit_go=1, din_active_low=True)
    b = DinButton(cfg)
    din = np.full(40, 3)
    din[5:8] = 1  # go pressed (bit 1 low)
    din[20:22] = 2  # stop pressed
    din[30:32] = 2  # stop again: already stopped, no mark
    assert [(m.kind, m.counter) for m in b.process(block(din))] == [("go", 5), ("stop", 20)]


def test_logic_rejects_unknown_mode():
    with pytest.raises(ValueError, match="mode"):
        ButtonLogic("morse")


def ev(kind, t_ms, seq, line=17, gseq=None):
    return EdgeEvent(kind, int(t_ms * 1e6), line, gseq if gseq is not None else seq, seq)


def test_gpio_debounce_keeps_first_edge_time_and_counts_seq_gaps():
    g = GpioButton(ButtonConfig(mode="toggle", source="gpio", debounce_ms=20))
    g.bind_offsets(17)
    events = [
        ev(R, 1000.0, 1),
        ev(F, 1000.4, 2),
        ev(R, 1001.1, 3),
        ev(F, 1150.0, 4),  # press+bounce
        ev(R, 3000.0, 7),
        ev(F, 3003.0, 8),  # seq 5, 6 lost; a second press
    ]
    marks = g.process(events)
    assert [(m.kind, m.host_time) for m in marks] == [("go", 1.0), ("stop", 3.0)]
    assert g.seq_gaps == 2 and g.bounces == 3


def test_gpio_marks_are_placed_on_the_board_timebase():
    cs = ClockSync(500.0)
    for k in range(0, 5000, 5):  # an ideal link: sample k at 100 + k * 2 ms
        cs.update(k, 100.0 + k * 0.002)
    g = GpioButton(ButtonConfig(mode="level", source="gpio", initial="moving"), clock=cs)
    g.bind_offsets(4)
    (m,) = g.process([ev(R, 104_000.0, 1, line=4)])
    assert m.kind == "stop" and m.counter == pytest.approx(2000, abs=0.05)


@pytest.mark.skipif(not glob.glob("/dev/gpiochip*"), reason="no GPIO chip on this machine")
def test_real_chip_line_can_be_requested():
    chip = sorted(glob.glob("/dev/gpiochip*"))[0]
    from hal.config import GpioConfig

    g = GpioButton(ButtonConfig(source="gpio", gpio=GpioConfig(chip=chip, line=0)))
    g.open()
    try:
        assert g.poll(0.01) == []
    finally:
        g.close()
