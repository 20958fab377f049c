"""The fake board lap after lap: hal's ``kind = "fake"`` source, reopened at each lap's end.

hal's :class:`hal.fake.FakeSource` serves one simulated survey of the route and then
falls silent. For ``insd run`` with no config the daemon surveys the route again and
again; this wrapper opens a fresh fake source when the previous lap has been read to
its last frame and shifts its counter by the frames before it, so the sample counter
(the timebase) runs on continuously and lap ``k`` is counters ``k*n .. (k+1)*n - 1``.
"""

from __future__ import annotations

from hal.frames import FrameBlock
from hal.source import DelegatingSource, Source, make_source


class LapSource(DelegatingSource):
    """A fake source that starts the next lap when one is done (``lap_samples`` each)."""

    kind = "fake-laps"

    def __init__(self, config):
        super().__init__(config)
        self.lap = 0
        self.lap_samples = self._lap_length()
        self._last = -1  # last counter handed out, continuous

    def _lap_length(self) -> int:
        from hal.fake import scenario_of
        from hal.sim import simulate_scenario

        return int(simulate_scenario(scenario_of(self.config)).samples.shape[0])

    def _make_inner(self) -> Source:
        return make_source(self.config)

    def read(self, max_frames: int = 1024, timeout: float = 0.1) -> FrameBlock:
        blk = super().read(max_frames, timeout)
        if len(blk):
            blk.counter += self.lap * self.lap_samples
            self._last = int(blk.counter[-1])
        elif self.inner is not None and self._last == (self.lap + 1) * self.lap_samples - 1:
            self._next_lap()
        return blk

    def _next_lap(self) -> None:
        self._retire()  # the lap's counters stay in health()
        self.lap += 1
        self.open()

    def take_resets(self) -> list:
        """The lap's board restarts, on the continuous counter."""
        off = self.lap * self.lap_samples
        return [
            r._replace(counter=r.counter + off, last=r.last + off) for r in super().take_resets()
        ]
