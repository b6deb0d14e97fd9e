"""Progress reporting for long runs: a bar on a terminal, quiet in CI or when piped."""

from __future__ import annotations

import logging
import os
import sys
import time

log = logging.getLogger("pipeline")


def interactive() -> bool:
    """True when stderr is a terminal and we are not in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


class Progress:
    """Progress in simulated time (or any monotone measure) with wall time and ETA.

    Parameters
    ----------
    total : float
        The end value of the measure (e.g. the final dimensionless time).
    unit : str
        Label of the measure (``"tau_m"``).
    enabled : bool, optional
        Force the bar on or off; default: on only on an interactive terminal.
    """

    def __init__(self, total: float, unit: str = "", desc: str = "", enabled: bool | None = None):
        self.total, self.unit, self.desc = float(total), unit, desc
        self.enabled = interactive() if enabled is None else enabled
        self.start = time.perf_counter()
        self._bar = None
        self._last_log = self.start
        self._redirect = None
        if self.enabled:
            from tqdm import tqdm
            from tqdm.contrib.logging import logging_redirect_tqdm

            # ETA from the recent rate (smoothing near 1): a run's rate in simulated time changes
            # by orders of magnitude (bundling early, a long quiet tail), so the average since
            # the start, or tqdm's default moving average, is far off
            self._bar = tqdm(total=self.total, unit=unit, desc=desc, leave=False, file=sys.stderr,
                             smoothing=0.9, mininterval=0.5,
                             bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} "
                                        + unit + " [{elapsed}<{remaining}]")
            # log lines (the 30-second progress line, warnings) are written above the bar
            # instead of through it
            self._redirect = logging_redirect_tqdm(loggers=[logging.getLogger(), log])
            self._redirect.__enter__()
        self._n = 0.0

    def update(self, value: float) -> None:
        """Report that the run has reached ``value`` of ``total``."""
        value = min(float(value), self.total)
        if self._bar is not None and value > self._n:
            self._bar.update(value - self._n)
        self._n = max(self._n, value)
        now = time.perf_counter()
        if now - self._last_log > 30.0:
            self._last_log = now
            log.info("%s: %.4g / %.4g %s after %.1f s", self.desc, self._n, self.total, self.unit, now - self.start)

    def close(self) -> None:
        if self._redirect is not None:
            self._redirect.__exit__(None, None, None)
            self._redirect = None
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
