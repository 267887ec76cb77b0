"""MAVLink time synchronisation (``TIMESYNC``) between the companion and the flight controller.

The companion sends ``TIMESYNC(tc1=0, ts1=t_local)`` (ns); the flight controller answers with ``tc1`` its own
time (ns since its boot, the base of ``time_boot_ms``) and ``ts1`` echoed. With the answer's arrival at
``t_back``, the round trip is ``rtt = t_back − ts1`` and, for a symmetric path, the flight controller's clock read
``tc1`` at the local time ``(ts1 + t_back) / 2``: ``offset = tc1 − (ts1 + t_back) / 2``, with an error of at most
``rtt / 2`` whatever the asymmetry. :class:`TimeSync` keeps the answers of the last ``window`` requests and uses
the one with the smallest round trip (the least queued), as the runtime's camera clock offset uses the smallest
delay. Answers whose ``ts1`` is not one of its own pending requests (another companion's, a late duplicate) or
whose round trip exceeds ``max_rtt_s`` are ignored. PX4 (``mavlink_timesync``) answers exactly this way; it also
sends its own requests, which the companion answers with ``tc1`` its clock (:meth:`TimeSync.answer`).

With it, the flight controller's attitude is placed by its own stamp (``time_boot_ms``) instead of its arrival,
which takes the link's queueing out of the attitude's time (docs/runtime.md, "Time synchronisation").
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Deque, Dict, Optional, Tuple

__all__ = ["TimeSync"]


class TimeSync:
    """The flight controller's clock against the local monotonic clock, from TIMESYNC round trips."""

    def __init__(self, window: int = 20, max_rtt_s: float = 0.05, max_pending: int = 50) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window must be an int ≥ 1, got {window!r}")
        if not (isinstance(max_rtt_s, (int, float)) and math.isfinite(max_rtt_s) and max_rtt_s > 0):
            raise ValueError(f"max_rtt_s must be a finite number > 0 (s), got {max_rtt_s!r}")
        self.max_rtt_s = float(max_rtt_s)
        self._lock = threading.Lock()
        self._pending: Dict[int, None] = {}
        self._max_pending = int(max_pending)
        self._samples: Deque[Tuple[float, float]] = deque(maxlen=window)  # (rtt s, offset s)
        self.answers = 0
        """Answers used (matched and within max_rtt_s)."""
        self.ignored = 0
        """Answers ignored: not one of ours, or too slow."""

    def request(self, t_local_s: float) -> int:
        """The ``ts1`` (ns) of a request sent at the local time t_local_s (s); it is remembered until answered."""
        ts1 = int(round(t_local_s * 1e9))
        with self._lock:
            self._pending[ts1] = None
            while len(self._pending) > self._max_pending:
                self._pending.pop(next(iter(self._pending)))
        return ts1

    def on_answer(self, tc1_ns: int, ts1_ns: int, t_back_s: float) -> bool:
        """An answer (tc1: the flight controller's time, ts1: our request's echo, both ns) arriving at the local time
        t_back_s (s); True when it was used."""
        with self._lock:
            if int(ts1_ns) not in self._pending or tc1_ns <= 0:
                self.ignored += 1
                return False
            del self._pending[int(ts1_ns)]
            t_sent = ts1_ns * 1e-9
            rtt = t_back_s - t_sent
            if not 0.0 <= rtt <= self.max_rtt_s:
                self.ignored += 1
                return False
            self._samples.append((rtt, tc1_ns * 1e-9 - 0.5 * (t_sent + t_back_s)))
            self.answers += 1
            return True

    @staticmethod
    def answer(tc1_ns: int, ts1_ns: int, t_local_s: float) -> Optional[Tuple[int, int]]:
        """The reply (tc1, ts1) to the flight controller's own request (tc1 = 0): our clock and its ts1 echoed;
        None for a message that is an answer, not a request."""
        if tc1_ns != 0:
            return None
        return int(round(t_local_s * 1e9)), int(ts1_ns)

    @property
    def offset_s(self) -> Optional[float]:
        """Flight-controller time − local time (s), from the quickest recent round trip; None before one."""
        with self._lock:
            if not self._samples:
                return None
            return min(self._samples)[1]

    @property
    def rtt_s(self) -> Optional[float]:
        """That round trip (s): twice the offset's error bound."""
        with self._lock:
            return min(self._samples)[0] if self._samples else None

    def local_time(self, fc_time_s: float) -> Optional[float]:
        """The local time (s) of a flight-controller time (s since its boot); None before a round trip."""
        off = self.offset_s
        return None if off is None else fc_time_s - off
