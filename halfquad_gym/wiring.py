"""The wiring self-test (``halfquad check --hardware``): what a new Aero is, before anything drives it in earnest.

:func:`check_wiring` opens the card through :class:`~halfquad_gym.hardware.HardwarePlant`
(so the watchdog, the safety trips and Quanser's start and stop sequence are all in
force), and then:

1. reads every channel once: the four encoders, the gyro (3000 to 3002), the
   accelerometer (4000 to 4002), the encoder velocities (14000 to 14003) and the
   motor currents (analog inputs 0 and 1);
2. refuses to go on if the yaw is moving;
3. applies two short pulses of at most 3 V (positive, then negative), each followed by
   a coast at 0 V;
4. checks that the yaw encoder counts, and that a positive voltage turns the yaw
   positive (``motor_signs``);
5. finds which gyro axis follows the encoder's rate, and with which sign, by a
   least-squares gain and a correlation against the encoder's differentiated counts,
   and compares the encoder-velocity channel (14003) with the same rate;
6. measures the loop's timing at the configured rate.

The result is a :class:`WiringReport`: a table for people, and the
:class:`~halfquad_gym.hardware.HardwareConfig` to use from now on, with the gyro axis
found (``rate_source="gyro"``), or the encoder velocity that Quanser's own driver
reads when no axis follows.  A fault (the yaw moving, nothing moving, a dead encoder,
a reversed motor sign, a late loop, a safety trip) is named with its fix, and no
configuration is offered.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .hardware import (
    ACCEL_CHANNELS,
    GYRO_CHANNELS,
    VELOCITY_CHANNELS,
    HardwareConfig,
    HardwarePlant,
    SafetyTrip,
)
from .units import DEG

__all__ = ["WiringReport", "check_wiring", "MAX_PULSE_VOLTAGE"]

#: the largest pulse the check applies, V
MAX_PULSE_VOLTAGE = 3.0
#: a gyro axis follows the encoder when its correlation with the encoder's rate is at least this ...
MIN_CORRELATION = 0.9
#: ... and its gain is within this factor of 1
GAIN_TOLERANCE = 0.3


@dataclass
class WiringReport:
    """What :func:`check_wiring` found.

    Attributes
    ----------
    config : HardwareConfig or None
        The configuration to use from now on; ``None`` when there is a fault.
    channels : dict
        Every channel read once at rest: ``{"encoder 3": counts, "other 3002": rad/s, ...}``.
    pulses : dict
        Yaw displacement (deg) and peak encoder rate (deg/s) under each pulse.
    rates : dict
        Per rate channel (``"3000"`` ... ``"14003"``): gain and correlation against the
        encoder's rate, the sign, and whether it follows.
    timing : dict
        The plant's timing summary over the pulses (periods, late periods, lateness).
    faults, notes : list of str
        What is wrong, each with its fix; and what is worth knowing.
    """

    config: HardwareConfig | None
    channels: dict[str, float] = field(default_factory=dict)
    pulses: dict[str, float] = field(default_factory=dict)
    rates: dict[str, dict[str, Any]] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)
    faults: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No fault."""
        return not self.faults

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: everything but the config (which :meth:`HardwareConfig.save` writes beside it)."""
        return {
            "ok": self.ok,
            "channels": self.channels,
            "pulses": self.pulses,
            "rates": self.rates,
            "timing": self.timing,
            "faults": self.faults,
            "notes": self.notes,
        }

    def table(self) -> str:
        """The report as a person reads it (markdown tables)."""
        lines = ["| channel | reading at rest |", "|---|---|"]
        lines += [f"| {k} | {v:.6g} |" for k, v in self.channels.items()]
        lines += ["", "| pulse | yaw moved (deg) | peak rate (deg/s) |", "|---|---|---|"]
        for sign in ("+", "-"):
            lines.append(
                f"| {sign}{self.pulses.get('volts', 0):g} V | {self.pulses.get(sign + 'moved_deg', 0):+.2f} "
                f"| {self.pulses.get(sign + 'peak_rate_deg', 0):+.1f} |"
            )
        lines += ["", "| rate channel | gain vs encoder | correlation | follows |", "|---|---|---|---|"]
        for ch, r in self.rates.items():
            lines.append(f"| {ch} | {r['gain']:+.3f} | {r['correlation']:+.3f} | {'yes' if r['follows'] else 'no'} |")
        t = self.timing
        if t:
            lines += [
                "",
                f"timing: the card sampling at {t.get('sample_rate', 0):g} Hz, the control period "
                f"{t.get('dt', 0):g} s ({1 / t['dt'] if t.get('dt') else 0:g} Hz): {t.get('missed_deadlines', 0)} "
                f"of {t.get('periods', 0)} periods late, largest lateness {1e3 * t.get('max_lateness_s', 0):.2f} ms",
            ]
        lines += [f"NOTE: {n}" for n in self.notes]
        lines += [f"FAULT: {f}" for f in self.faults]
        return "\n".join(lines)


def _fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares gain of ``y ~ k x`` and the correlation of ``x`` and ``y`` (0 where either is constant)."""
    sx, sy = float(np.std(x)), float(np.std(y))
    if sx == 0.0 or sy == 0.0:
        return 0.0, 0.0
    return float(np.dot(x, y) / np.dot(x, x)), float(np.corrcoef(x, y)[0, 1])


def check_wiring(
    config: HardwareConfig | None = None,
    card: Any = None,
    *,
    dt: float = 0.02,
    pulse_voltage: float = MAX_PULSE_VOLTAGE,
    pulse_seconds: float = 1.0,
    coast_seconds: float = 1.5,
    still_seconds: float = 0.5,
    progress: Callable[[str], None] | None = None,
) -> WiringReport:
    """Run the wiring self-test on the Aero that ``config`` names (or on ``card``).

    Parameters
    ----------
    config : HardwareConfig, optional
        The wiring to test (the Aero 2 defaults).  Its ``motor_signs``, encoder and
        timing are checked; the rate channels are found, whatever it says of them.
    card : object, optional
        An open card (e.g. :class:`~halfquad_gym.hardware.SimulatedHIL`); by default the
        real card is opened.
    dt : float
        The control period the loop's timing is measured at, s.
    pulse_voltage : float
        The pulses' voltage, V, in (0, 3].
    pulse_seconds, coast_seconds, still_seconds : float
        Each pulse's length, the coast after it, and the rest that must be still, s.
    progress : callable, optional
        Called with a line of text at each stage.

    Returns
    -------
    WiringReport
    """
    cfg = config if config is not None else HardwareConfig()
    if not (0.0 < pulse_voltage <= MAX_PULSE_VOLTAGE):
        raise ValueError(f"pulse_voltage={pulse_voltage!r} V; allowed (0, {MAX_PULSE_VOLTAGE:g}] V")
    for name, v in (
        ("pulse_seconds", pulse_seconds),
        ("coast_seconds", coast_seconds),
        ("still_seconds", still_seconds),
    ):
        if not (0.0 < v <= 10.0):
            raise ValueError(f"{name}={v!r} s; allowed (0, 10] s")
    say = progress or (lambda line: None)
    # the check's own loop: the rate from the encoder velocity (its trips compare two encoder readings, so a
    # gyro on another axis cannot trip it), every gyro axis monitored
    test_cfg = replace(cfg, rate_source="encoder_velocity", trip_log=None)
    report = WiringReport(config=None)
    say(f"opening {cfg.card} board {cfg.board}")
    plant = HardwarePlant(dt, test_cfg, card=card, monitor=GYRO_CHANNELS)
    try:
        report.channels = _read_all(plant.card)
        say("checking that the yaw is at rest")
        n_still = max(1, int(round(still_seconds / dt)))
        for _ in range(n_still):
            plant.apply(0.0)
        rest = np.array(plant.monitored)
        moved = float(np.ptp(rest[:, 2]))
        fastest = float(np.max(np.abs(rest[:, 3])))
        if moved > 2.5 * plant.params.encoder_resolution or fastest > cfg.still_rate_deg * DEG:
            report.faults.append(
                f"the yaw is moving ({fastest / DEG:.1f} deg/s, {moved / DEG:.2f} deg in {still_seconds:g} s): hold "
                "the Aero still, or let it come to rest, and run the check again"
            )
            return report
        bias = rest[:, 4:].mean(axis=0)
        plant.monitored.clear()
        n_on, n_off = int(round(pulse_seconds / dt)), int(round(coast_seconds / dt))
        program = [pulse_voltage] * n_on + [0.0] * n_off + [-pulse_voltage] * n_on + [0.0] * n_off
        say(f"pulses of +{pulse_voltage:g} V and -{pulse_voltage:g} V, {pulse_seconds:g} s each")
        try:
            for u in program:
                plant.apply(u)
        except SafetyTrip as exc:
            report.faults.append(f"a safety trip stopped the pulses: {exc}")
        s = plant.summary()
        report.timing = {**s, "sample_rate": cfg.sample_rate, "dt": dt}
        if s["missed_deadlines"] > cfg.max_missed_fraction * max(s["periods"], 1):
            report.faults.append(
                f"the loop ran late at {cfg.sample_rate:g} Hz: {s['missed_deadlines']} of {s['periods']} periods, the "
                f"largest {1e3 * s['max_lateness_s']:.1f} ms late (deadline {1e3 * s['deadline_s']:.1f} ms): close "
                "other programs, use a direct USB port, or run the reader task at the control rate (sample_rate = 1/dt)"
            )
    finally:
        plant.close()
    if report.faults:
        return report
    samples_per_period = int(round(dt * cfg.sample_rate))
    _analyse(report, np.array(plant.monitored), bias, cfg, (n_on + n_off) * samples_per_period, pulse_voltage)
    if report.ok:
        report.config = _found_config(cfg, report)
    return report


def _read_all(card: Any) -> dict[str, float]:
    """Every Aero 2 channel once (immediate I/O), labelled."""
    out: dict[str, float] = {}
    enc = np.array([0, 1, 2, 3], dtype=np.uint32)
    counts = np.zeros(4, dtype=np.int32)
    card.read_encoder(enc, 4, counts)
    out.update({f"encoder {c}": float(v) for c, v in zip(enc, counts, strict=True)})
    oth = np.array([*GYRO_CHANNELS, *ACCEL_CHANNELS, *VELOCITY_CHANNELS], dtype=np.uint32)
    vals = np.zeros(oth.size, dtype=np.float64)
    card.read_other(oth, int(oth.size), vals)
    out.update({f"other {c}": float(v) for c, v in zip(oth, vals, strict=True)})
    ana = np.array([0, 1], dtype=np.uint32)
    amps = np.zeros(2, dtype=np.float64)
    try:
        card.read_analog(ana, 2, amps)
        out.update({f"current {c} (A)": float(v) for c, v in zip(ana, amps, strict=True)})
    except Exception:  # a card without current sensing on these channels (the Aero 1)
        out["current (A)"] = math.nan
    return out


def _analyse(
    report: WiringReport, rows: np.ndarray, bias: np.ndarray, cfg: HardwareConfig, half: int, volts: float
) -> None:
    """Motion, motor sign, encoder, gyro axis and velocity channel from the pulses' samples.

    ``half`` is the number of samples of one pulse with its coast.
    """
    t, yaw, vel = rows[:, 0], rows[:, 2], rows[:, 3]
    gyro = rows[:, 4:] - bias
    T = float(np.median(np.diff(t)))
    k = max(1, int(round(0.05 / T)))  # the encoder's rate over 0.05 s
    enc_rate = np.zeros_like(yaw)
    enc_rate[k:-k] = (yaw[2 * k :] - yaw[: -2 * k]) / (2 * k * T)
    first, second = slice(0, half), slice(half, None)  # each pulse with its coast
    up, down = float(yaw[first][-1] - yaw[0]), float(yaw[second][-1] - yaw[second][0])
    report.pulses = {
        "volts": volts,
        "+moved_deg": up / DEG,
        "-moved_deg": down / DEG,
        "+peak_rate_deg": float(enc_rate[first][np.argmax(np.abs(enc_rate[first]))]) / DEG,
        "-peak_rate_deg": float(enc_rate[second][np.argmax(np.abs(enc_rate[second]))]) / DEG,
    }
    q = 2.0 * math.pi / cfg.counts_per_rev
    gyro_peak = float(np.max(np.abs(gyro))) if gyro.size else 0.0
    encoder_moved = max(abs(up), abs(down)) > 3 * q or float(np.ptp(yaw)) > 3 * q
    if not encoder_moved:
        if gyro_peak > 5.0 * DEG:
            report.faults.append(
                f"the yaw encoder (channel {cfg.encoder_channel}) did not count while the gyro saw the yaw turn (up to "
                f"{gyro_peak / DEG:.0f} deg/s): check the yaw encoder's cable and encoder_channel"
            )
        else:
            report.faults.append(
                f"the yaw did not move under +/-{volts:g} V pulses: check that the amplifier is powered and both motor "
                "cables are plugged in, that nothing blocks the yaw, and that the two motors do not oppose each other "
                "(motor_signs)"
            )
        return
    if up < 0 and down > 0:
        flip = tuple(-s for s in cfg.motor_signs)
        report.faults.append(
            f"positive voltage turned the yaw negative: set motor_signs to ({flip[0]:+g}, {flip[1]:+g}) or swap the "
            "leads"
        )
    elif not (up > 0 and down < 0):
        report.faults.append(
            f"the yaw turned the same way under +{volts:g} V and -{volts:g} V ({up / DEG:+.2f} and {down / DEG:+.2f} "
            "deg): one motor may be disconnected or its sign reversed; check motor_signs and the motor cables"
        )
    moving = np.abs(enc_rate) > 2.0 * DEG
    if int(moving.sum()) < 10:
        report.notes.append("the yaw moved too slowly to identify the rate channels; they keep the configured values")
        return
    x = enc_rate[moving]
    for i, ch in enumerate(GYRO_CHANNELS):
        gain, corr = _fit(x, gyro[moving, i])
        follows = abs(corr) >= MIN_CORRELATION and abs(abs(gain) - 1.0) <= GAIN_TOLERANCE
        report.rates[str(ch)] = {
            "gain": gain,
            "correlation": corr,
            "sign": 1.0 if gain >= 0 else -1.0,
            "follows": follows,
        }
    gain, corr = _fit(x, vel[moving])
    follows = corr >= MIN_CORRELATION and abs(gain - 1.0) <= GAIN_TOLERANCE
    report.rates[str(cfg.velocity_channel)] = {"gain": gain, "correlation": corr, "sign": 1.0, "follows": follows}
    if not follows:
        report.faults.append(
            f"the encoder velocity (other input {cfg.velocity_channel}) does not follow the encoder's rate (gain "
            f"{gain:+.2f}, correlation {corr:+.2f}): check velocity_channel and counts_per_rev"
        )
    found = [ch for ch in GYRO_CHANNELS if report.rates[str(ch)]["follows"]]
    if not found:
        best = max(GYRO_CHANNELS, key=lambda c: abs(report.rates[str(c)]["correlation"]))
        report.notes.append(
            f"no gyro axis follows the encoder's rate (best {best}, correlation "
            f"{report.rates[str(best)]['correlation']:+.2f}): the yaw rate stays on the encoder velocity "
            f"({cfg.velocity_channel}), as in Quanser's driver"
        )
    elif len(found) > 1:
        report.notes.append(f"several gyro axes follow the yaw ({found}); the best correlated one is used")


def _found_config(cfg: HardwareConfig, report: WiringReport) -> HardwareConfig:
    """``cfg`` with the rate source the check found: the best gyro axis that follows, else the encoder velocity."""
    following = [c for c in GYRO_CHANNELS if report.rates.get(str(c), {}).get("follows")]
    if not following:
        return replace(cfg, rate_source="encoder_velocity")
    ch = max(following, key=lambda c: abs(report.rates[str(c)]["correlation"]))
    return replace(cfg, rate_source="gyro", gyro_channel=ch, gyro_sign=report.rates[str(ch)]["sign"])
