"""When the training loop logs, evaluates and saves: small schedule objects the loop asks."""

from __future__ import annotations

import math
import time


class Every:
    """True each time a counter (e.g. env steps) has reached the next multiple of `interval`
    since `start`; interval 0 never fires. Several multiples passed at once fire once."""

    def __init__(self, interval: int, start: int = 0):
        self.interval = interval
        self.next = (start // interval + 1) * interval if interval > 0 else math.inf
        self.last_fired: int | None = None

    def __call__(self, count: int) -> bool:
        if count < self.next:
            return False
        while self.next <= count:
            self.next += self.interval
        self.last_fired = count
        return True


class Clock:
    """True when `seconds` of monotonic time have passed since it last fired (or was made)."""

    def __init__(self, seconds: float, now: float | None = None):
        self.seconds = seconds
        self.last = time.monotonic() if now is None else now

    def __call__(self, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        if now - self.last < self.seconds:
            return False
        self.last = now
        return True
