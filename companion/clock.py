"""The daemon's clock: the event loop's monotonic time, optionally sped up.

Everything time-based in the daemon (tau, rates, timeouts, receive stamps) reads this clock and
sleeps through it, so ``evoguard demo`` can fly a scenario faster than real time against a mock
that is sped up by the same factor, and replay can drive the same code from log time.
"""

from __future__ import annotations

import asyncio


class Clock:
    """Monotonic seconds since creation, times ``scale`` (1.0: real time)."""

    def __init__(self, scale: float = 1.0) -> None:
        if not scale > 0:
            raise ValueError(f"scale: must be > 0, got {scale}")
        self.scale = scale
        self._loop = asyncio.get_running_loop()
        self._t0 = self._loop.time()

    def __call__(self) -> float:
        return (self._loop.time() - self._t0) * self.scale

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds) / self.scale)

    async def sleep_until(self, t: float) -> None:
        await self.sleep(t - self())
