"""The safety supervisor of a :class:`~halfquad_gym.hardware.HardwarePlant`: what trips it, and the trip's log.

It watches every write and every sample and says when to stop, in a sentence that
names the limit and the :class:`~halfquad_gym.hardware.HardwareConfig` field that sets
it; the plant then sets 0 V, turns the amplifiers off and raises.  The checks:

* **banging**: the write that makes ``max_reversals`` full reversals (at
  ``reversal_fraction`` of the limit or more) within ``reversal_window``;
* **the rate**: the yaw rate, from the rate channel or the encoder, above ``max_rate_deg``;
* **the wiring**: the encoder's rate and the rate channel's disagreeing by more than
  ``disagreement_deg`` for ``disagreement_time``;
* **the loop**: more than ``max_missed_fraction`` of the periods late, in closed loop.

The last minute of samples goes into the trip's CSV (``HardwareConfig.trip_log_path``).
"""

from __future__ import annotations

import collections
import csv
import io
from pathlib import Path

from ..fileio import atomic_write_text
from ..units import DEG
from .config import ARMATURE_OHMS, HardwareConfig

__all__ = ["Supervisor"]


class Supervisor:
    """The checks of one plant, at its card's sample period ``sample_period`` (s).

    Each check returns the reason to trip, or ``None``.
    """

    def __init__(self, config: HardwareConfig, sample_period: float) -> None:
        self.config = config
        self._T = sample_period
        w = max(2, int(round(0.1 * config.sample_rate)))  # 0.1 s window for the encoder/rate check
        self._win_yaw: collections.deque[float] = collections.deque(maxlen=w + 1)
        self._win_rate: collections.deque[float] = collections.deque(maxlen=w)
        #: the last minute of samples, (card time, voltage, yaw, rate): the trip log
        self.recent: collections.deque[tuple[float, float, float, float]] = collections.deque(
            maxlen=int(60 * config.sample_rate)
        )
        self._disagree = 0.0
        self.new_episode()

    def new_episode(self) -> None:
        """Forget the reversals (an episode starts from rest)."""
        self._strong_sign = 0.0  # sign of the last write at reversal_fraction of the limit or more
        self._reversals: collections.deque[float] = collections.deque()  # card times of the recent reversals

    def rearmed(self) -> None:
        """The card was re-armed: its samples start afresh."""
        self._win_yaw.clear()
        self._win_rate.clear()
        self._disagree = 0.0

    def write(self, u: float, t: float) -> str | None:
        """Before writing ``u`` (V) at card time ``t``: the reversal that makes ``max_reversals`` within
        ``reversal_window`` (banging).

        A full reversal from +24 V to -24 V through the Aero 2's 8.4 ohm armature asks for about
        5.7 A, against its amplifier's 2 A peak and 0.5 A continuous.
        """
        c = self.config
        if c.max_reversals == 0 or abs(u) < c.reversal_fraction * c.voltage_limit:
            return None
        sign = 1.0 if u > 0 else -1.0
        reason = None
        if self._strong_sign == -sign:
            rev = self._reversals
            rev.append(t)
            while rev and rev[0] < t - c.reversal_window + 1e-9:
                rev.popleft()
            if len(rev) >= c.max_reversals:
                reason = (
                    f"the voltage reversed {len(rev)} times within {c.reversal_window:g} s between writes of at "
                    f"least {c.reversal_fraction:.0%} of the {c.voltage_limit:g} V limit: the policy is banging "
                    f"between the limits, and each full reversal asks the amplifier for about "
                    f"{2 * c.voltage_limit / ARMATURE_OHMS:.1f} A (an Aero 2's gives 2 A peak, 0.5 A continuous). "
                    "The stop is set by HardwareConfig.max_reversals (0 turns it off), reversal_fraction and "
                    "reversal_window"
                )
        self._strong_sign = sign
        return reason

    def sample(self, t: float, u: float, yaw: float, rate: float) -> str | None:
        """One sample (card time, voltage in effect, yaw, rate): the rate limit and the wiring check."""
        c = self.config
        self.recent.append((t, u, yaw, rate))
        wy, wr = self._win_yaw, self._win_rate
        wy.append(yaw)
        wr.append(rate)
        enc_rate = None
        if len(wy) == wy.maxlen:
            enc_rate = (wy[-1] - wy[0]) / ((len(wy) - 1) * self._T)
            mean_rate = sum(wr) / len(wr)
            if abs(enc_rate - mean_rate) > c.disagreement_deg * DEG:
                self._disagree += self._T
                if self._disagree > c.disagreement_time:
                    return (
                        f"the encoder ({enc_rate / DEG:.1f} deg/s) and the {c.rate_source} rate "
                        f"({mean_rate / DEG:.1f} deg/s) disagreed by more than {c.disagreement_deg:g} deg/s for "
                        f"{c.disagreement_time:g} s: check the wiring, encoder_sign and gyro_sign "
                        "(halfquad check --hardware finds them)"
                    )
            else:
                self._disagree = 0.0
        fastest = max(abs(rate), abs(enc_rate) if enc_rate is not None else 0.0)
        if fastest > c.max_rate_deg * DEG:
            return f"the yaw rate reached {fastest / DEG:.0f} deg/s (limit max_rate_deg={c.max_rate_deg:g})"
        return None

    def periods(self, periods: int, missed: int) -> str | None:
        """After a closed-loop period: too many late ones (their voltage came after its deadline)."""
        c = self.config
        if periods >= c.min_periods and missed > c.max_missed_fraction * periods:
            return (
                f"{missed} of {periods} periods were late (their voltage came more than "
                f"{c.deadline_fraction:g} dt after the sample; allowed {c.max_missed_fraction:.0%}): the loop "
                "cannot keep up with dt"
            )
        return None

    def write_log(self, path: Path | None) -> str:
        """The last samples into the trip's CSV at ``path`` (atomically); what the trip's message adds."""
        if path is None:
            return ""
        try:
            buf = io.StringIO()
            w = csv.writer(buf)
            w.writerow(["t", "voltage", "yaw", "gyro"])
            w.writerows([f"{t:.6f}", f"{u:.6g}", f"{y:.10g}", f"{g:.10g}"] for t, u, y, g in self.recent)
            atomic_write_text(path, buf.getvalue())
            return f"; the last {len(self.recent)} samples are in {path}"
        except OSError as exc:
            return f"; the trip log could not be written ({exc})"
