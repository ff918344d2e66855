"""Physical, sensor and actuator constants of the Quanser Aero half-quadrotor.

Every constant the simulator uses lives in :class:`AeroParams`, with its unit and
source.  The lab guide's symbols are kept (``Jy``, ``Dy``, ``Kyp``).  Five named
profiles are provided:

* ``ideal``: the lab guide's transfer-function model with voltage saturation only: no
  friction, no thrust lag, perfect sensors.
* ``lab`` (the default): Coulomb and static friction, encoder quantisation, gyro bias and noise,
  saturation; no thrust lag.  The friction is calibrated so that the guide's PD
  reproduces the final value and the missing overshoot of the guide's hardware run
  (Fig. 3.6); see ``halfquad identify --experiment calibrate`` and
  :mod:`agents.commands.calibrate`.
* ``aero2``: Quanser's published figures for the Aero 2 (``5_research/aero2/simulink/2dof_heli_PD/``:
  CAD inertia, identified damping and thrust gain), its Coulomb-dominated yaw
  friction and its rotor lag; see :data:`AERO2_SOURCES`.  The viscous damping is
  about a tenth of the guide's, so friction, not damping, slows the yaw down.
* ``randomized``: ``lab`` plus per-episode domain randomisation of ``Jy``, ``Dy``, ``Kyp``, the
  friction, the rotor lag (0 to 0.05 s), a dead zone (0 to 0.5 V) and the gyro bias
  (see :data:`RANDOMIZATION` and :data:`RANDOMIZATION_SOURCES`).
* ``aero2-randomized``: ``aero2`` plus per-episode randomisation over the spread of the public Aero 2
  figures: rotor lag 0.13 to 0.19 s, viscous damping 0.001 to 0.0061 N m s/rad,
  Coulomb friction 0.0035 to 0.005 N m, static friction 0.006 to 0.0095 N m and
  ``Kyp`` within +/-15 %; sensors as on ``lab`` (see :data:`AERO2_RANDOMIZATION` and
  :data:`AERO2_RANDOMIZATION_SOURCES`).

A :class:`Profile` bundles a name, the nominal :class:`AeroParams` and the
randomisation (or ``None``); :func:`get_profile` returns one.

Profile files
-------------
:meth:`AeroParams.save` writes a plant as JSON, each field with its value, unit and
source (e.g. the identification experiment that measured it), and
:meth:`AeroParams.load` reads it back.  Every ``profile=`` argument (``gym.make``, the
benchmark, the CLI's ``--profile``) also accepts the path of such a file
(``"my_aero.json"``): a plant named after the file.  A field may carry an
``"interval": [lo, hi]``, the identification's confidence interval (``halfquad identify
--save-profile`` writes them from its bootstrap); the file is then a randomised
profile, each such field drawn uniformly within its interval at every reset
(:func:`randomization_from_intervals`).  A file without intervals is a fixed plant.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .fileio import atomic_write_text, read_json
from .profile_data import (
    AERO2_RANDOMIZATION,
    AERO2_RANDOMIZATION_SOURCES,
    AERO2_SOURCES,
    RANDOMIZATION,
    RANDOMIZATION_SOURCES,
    ZERO_NOMINAL_RANGES,
)
from .streams import RowDraws

__all__ = [
    "AeroParams",
    "Profile",
    "PROFILES",
    "RANDOMIZATION",
    "ZERO_NOMINAL_RANGES",
    "RANDOMIZATION_SOURCES",
    "AERO2_SOURCES",
    "AERO2_RANDOMIZATION",
    "AERO2_RANDOMIZATION_SOURCES",
    "randomization_from_intervals",
    "inertia_from_geometry",
    "get_profile",
    "is_profile_file",
    "sample_params",
    "sample_params_batch",
    "validate_dt",
    "DT_RANGE",
    "PROFILE_FORMAT",
]

#: the ``format`` tag of a profile file (:meth:`AeroParams.save`)
PROFILE_FORMAT = "halfquad_gym.AeroParams/1"

INCH = 0.0254  # m

#: Smallest nonzero thrust lag, s (shorter lags are physically instantaneous)
MIN_LAG = 1e-4

#: Smallest nonzero encoder-velocity window, s (a card's count difference over one 1 kHz sample)
MIN_VELOCITY_WINDOW = 1e-3

#: Allowed control periods, s.  500 Hz (QUARC's rate) to 10 Hz.
DT_RANGE = (0.001, 0.1)


def inertia_from_geometry() -> float:
    """Yaw moment of inertia from the Aero's masses and lengths.

    Follows Quanser's ``quanser_aero_parameters.m``: body tube as a rod about its
    centre, yoke as a solid cylinder, and each motor/guard/propeller assembly as a
    point mass at 6.25 in.

    Returns
    -------
    float
        ``Jy`` in kg m^2 (0.0219921).
    """
    j_body = 0.094 * (6.5 * INCH) ** 2 / 12.0  # body tube, m L^2 / 12
    j_yoke = 0.526 * 0.02**2 / 2.0  # yoke, m r^2 / 2
    j_prop = 0.43 * (6.25 * INCH) ** 2  # one motor + guard + propeller, m r^2
    return j_body + 2.0 * j_prop + j_yoke


def _f(default: float, unit: str, source: str, lo: float, hi: float, lo_open: bool = False) -> Any:
    """A dataclass field carrying its unit, source and allowed range."""
    return field(
        default=default,
        metadata={"unit": unit, "source": source, "range": (lo, hi), "lo_open": lo_open},
    )


@dataclass(frozen=True)
class AeroParams:
    """Constants of one half-quadrotor plant, its sensors and its amplifier.

    The equation of motion is ``Jy psi'' + Dy psi' = -2 Kyp v - T_f`` where ``v`` is
    the effective (lagged) motor voltage and ``T_f`` the Coulomb/static friction.
    Instances are immutable; use :func:`dataclasses.replace` to derive variants.
    Every field is validated on construction, and an invalid value raises
    ``ValueError`` naming the field and its allowed range.
    """

    # --- plant (lab guide, section 2; Quanser's quanser_aero_parameters.m) ----
    #: yaw moment of inertia, kg m^2 (body + 2 rotors + yoke, from geometry)
    Jy: float = _f(inertia_from_geometry(), "kg m^2", "quanser_aero_parameters.m", 0.0, 100.0, True)
    #: viscous yaw damping, N m s/rad (free-decay test, tau = Jy/Dy = 1.00 s)
    Dy: float = _f(0.0220, "N m s/rad", "quanser_aero_parameters.m; guide 2.2.1", 0.0, 100.0)
    #: cross-torque thrust gain, N m/V, nonzero (negative on the Aero)
    Kyp: float = _f(-0.0027, "N m/V", "quanser_aero_parameters.m; guide 2.2.3", -10.0, 10.0)

    # --- amplifier / thrust path ---------------------------------------------
    #: amplifier saturation, V (guide section 3.2, Quanser Aero user manual)
    voltage_limit: float = _f(24.0, "V", "guide 3.2; Aero user manual", 0.0, 1000.0, True)
    #: first-order lag from voltage to thrust torque, s (0 = none).  Aero 2
    #: courseware: rotor time constant about 0.165 s; thrust follows rotor speed.
    thrust_lag: float = _f(0.0, "s", "Aero 2 courseware rotor model", 0.0, 10.0)
    #: voltage scale of the thrust roll-off, V (0 = linear): the thrust path sees
    #: ``V0 tanh(u / V0)``, a thrust gain that drops at high voltage
    thrust_rolloff: float = _f(0.0, "V", "fit to guide Fig. 3.6 (calibrate)", 0.0, 1000.0)
    #: symmetric dead zone of the thrust path, V (0 = none)
    voltage_deadzone: float = _f(0.0, "V", "assumed; 0 unless identified", 0.0, 1000.0)

    # --- friction about the yaw axis ----------------------------------------
    #: Coulomb (kinetic) friction torque, N m (0 = none)
    coulomb_friction: float = _f(0.0, "N m", "fit to guide Fig. 3.6", 0.0, 10.0)
    #: static (breakaway) friction torque, N m, >= coulomb_friction
    static_friction: float = _f(0.0, "N m", "fit to guide Fig. 3.6", 0.0, 10.0)

    # --- sensors ----------------------------------------------------------
    #: yaw encoder resolution, counts/rev in quadrature (0 = ideal, unquantised)
    encoder_counts: int = _f(0, "counts/rev", "Aero user manual: 4096 (0.088 deg)", 0, 2**31)
    #: gyro white-noise standard deviation per sample, rad/s
    gyro_noise_std: float = _f(0.0, "rad/s", "TDK IIM-42652 + rotor vibration (assumed)", 0.0, 10.0)
    #: standard deviation of the gyro bias drawn at every reset, rad/s
    gyro_bias_std: float = _f(0.0, "rad/s", "TDK IIM-42652 ZRO +/-0.5 deg/s", 0.0, 10.0)
    #: gyro full-scale range, rad/s (readings saturate there)
    gyro_range: float = _f(math.radians(500.0), "rad/s", "TDK IIM-42652: +/-500 deg/s", 0.0, math.inf, True)
    #: where the yaw rate is read: 0 = the gyro; > 0 = the encoder's velocity, a card's count difference over
    #: this window, s (Quanser's Aero 2 driver reads it, other input 14003; :func:`sensors.encoder_velocity`)
    velocity_window: float = _f(0.0, "s", "0: the IMU's gyro (a card's encoder velocity when identified so)", 0.0, 1.0)

    def __post_init__(self) -> None:
        for name, lo, hi, lo_open, unit in field_checks():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"AeroParams.{name} must be a real number, got {value!r}")
            if not math.isfinite(value) and not (name == "gyro_range" and value == math.inf):
                raise ValueError(f"AeroParams.{name} must be finite, got {value!r}")
            if (value <= lo if lo_open else value < lo) or value > hi:
                lb = "(" if lo_open else "["
                raise ValueError(f"AeroParams.{name}={value!r} is out of range; allowed {lb}{lo}, {hi}] {unit}")
        if self.Kyp == 0.0:
            raise ValueError("AeroParams.Kyp must be nonzero (the Aero's value is -0.0027 N m/V), got 0")
        if self.static_friction < self.coulomb_friction:
            raise ValueError(
                "AeroParams.static_friction must be >= coulomb_friction "
                f"({self.static_friction} < {self.coulomb_friction} N m)"
            )
        if 0.0 < self.thrust_lag < MIN_LAG:
            raise ValueError(
                f"AeroParams.thrust_lag={self.thrust_lag!r} s is too small; allowed 0 (no lag) or [{MIN_LAG}, 10] s"
            )
        if 0.0 < self.velocity_window < MIN_VELOCITY_WINDOW:
            raise ValueError(
                f"AeroParams.velocity_window={self.velocity_window!r} s is too small; allowed 0 (the "
                f"gyro) or [{MIN_VELOCITY_WINDOW}, 1] s (the encoder's velocity)"
            )
        if self.encoder_counts != int(self.encoder_counts):
            raise ValueError(f"AeroParams.encoder_counts must be an integer, got {self.encoder_counts!r}")

    # --- derived quantities (lab guide, section 3.1) --------------------------
    @property
    def K(self) -> float:
        """Steady-state gain ``K = -2 Kyp / Dy``, rad/(V s)."""
        if self.Dy == 0.0:
            raise ValueError("K = -2 Kyp / Dy is undefined for Dy = 0")
        return -2.0 * self.Kyp / self.Dy

    @property
    def tau(self) -> float:
        """Time constant ``tau = Jy / Dy``, s."""
        if self.Dy == 0.0:
            raise ValueError("tau = Jy / Dy is undefined for Dy = 0")
        return self.Jy / self.Dy

    @property
    def encoder_resolution(self) -> float:
        """Encoder quantum, rad (0 if unquantised)."""
        return 0.0 if self.encoder_counts == 0 else 2.0 * math.pi / self.encoder_counts

    def describe(self) -> dict[str, dict[str, Any]]:
        """Each field's value, unit and source, for reports."""
        return {
            f.name: {"value": getattr(self, f.name), "unit": f.metadata["unit"], "source": f.metadata["source"]}
            for f in fields(self)
        }

    def to_dict(self) -> dict[str, float]:
        """Plain ``{field: value}`` mapping (round-trips through :meth:`from_dict`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AeroParams:
        """Build from a mapping; unknown keys raise ``ValueError`` listing the valid ones."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown AeroParams field(s) {unknown}; valid fields: {sorted(names)}")
        return cls(**data)

    def save(
        self,
        path: str | os.PathLike[str],
        sources: Mapping[str, str] | None = None,
        intervals: Mapping[str, tuple[float, float]] | None = None,
        interval_note: str = "",
    ) -> None:
        """Write the plant as a profile file (JSON), atomically.

        Parameters
        ----------
        path : str or path-like
            Target file, conventionally ``*.json``.
        sources : mapping of str to str, optional
            Per-field provenance replacing the default source text, e.g.
            ``{"Dy": "identified: free-decay, 2026-12-13"}``.  Unknown field names raise
            ``ValueError``.
        intervals : mapping of str to (float, float), optional
            Per-field confidence intervals ``(lo, hi)`` containing the value: the file
            becomes a randomised profile (see the module's *Profile files*).
        interval_note : str
            What the intervals are (level, method), kept in the file.
        """
        sources = dict(sources or {})
        intervals = dict(intervals or {})
        for what, keys in (("sources", sources), ("intervals", intervals)):
            unknown = sorted(set(keys) - _FIELD_NAMES)
            if unknown:
                raise ValueError(f"{what}: unknown AeroParams field(s) {unknown}; valid fields: {sorted(_FIELD_NAMES)}")
        for k, iv in intervals.items():
            _check_interval(k, iv, getattr(self, k), "intervals")
        desc: dict[str, dict[str, Any]] = self.describe()
        for k, text in sources.items():
            desc[k]["source"] = str(text)
        for k, (lo, hi) in intervals.items():
            desc[k]["interval"] = [float(lo), float(hi)]
        for d in desc.values():
            d["value"] = _json_number(d["value"])  # JSON has no infinity (gyro_range may be unbounded)
            if "interval" in d:
                d["interval"] = [_json_number(v) for v in d["interval"]]
        data: dict[str, Any] = {"format": PROFILE_FORMAT, "fields": desc}
        if intervals:
            data["intervals"] = interval_note or "confidence intervals"
        atomic_write_text(path, json.dumps(data, indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> AeroParams:
        """Read a profile file written by :meth:`save`.

        Fields the file leaves out keep the :class:`AeroParams` defaults (the ``ideal``
        plant).  A unit that differs from the field's, an unknown field or a malformed
        file raises ``ValueError`` naming the file and the problem.

        Parameters
        ----------
        path : str or path-like
            A ``*.json`` profile file.

        Returns
        -------
        AeroParams
        """
        return _read_profile_file(path)[0]


def _json_number(v: Any) -> Any:
    """``v`` for JSON: ``"inf"`` for an infinite float."""
    return "inf" if isinstance(v, float) and math.isinf(v) and v > 0 else v


def _check_interval(name: str, iv: Any, value: float, where: str) -> tuple[float, float]:
    """An interval ``(lo, hi)`` of field ``name``: numbers with ``lo <= value <= hi``."""
    shown = list(iv) if isinstance(iv, (list, tuple)) else iv
    ends = [math.inf if v == "inf" else v for v in iv] if isinstance(iv, (list, tuple)) else []
    if len(ends) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in ends):
        raise ValueError(f"{where}: the interval of {name!r} must be [lo, hi] (two numbers), got {shown!r}")
    lo, hi = float(ends[0]), float(ends[1])
    if math.isnan(lo) or math.isnan(hi) or not (lo <= value <= hi) or math.isinf(lo):
        raise ValueError(
            f"{where}: the interval of {name!r} must satisfy lo <= value <= hi, got {shown!r} for the value {value!r}"
        )
    return lo, hi


def _read_profile_file(path: str | os.PathLike[str]) -> tuple[AeroParams, dict[str, tuple[float, float]]]:
    """The plant of a profile file, and its fields' intervals (see :meth:`AeroParams.load`)."""
    p = os.fspath(path)
    data: Any = read_json(p, "profile file")
    if not isinstance(data, dict) or data.get("format") != PROFILE_FORMAT or not isinstance(data.get("fields"), dict):
        raise ValueError(f"{p}: not a profile file; expected a JSON object with format {PROFILE_FORMAT!r} and 'fields'")
    units = {f.name: f.metadata["unit"] for f in fields(AeroParams)}
    values: dict[str, Any] = {}
    raw: dict[str, Any] = {}
    for name, entry in data["fields"].items():
        if name not in units:
            raise ValueError(f"{p}: unknown AeroParams field {name!r}; valid fields: {sorted(units)}")
        if not isinstance(entry, dict) or "value" not in entry:
            raise ValueError(f"{p}: field {name!r} must be an object with 'value' (and 'unit', 'source')")
        unit = entry.get("unit", units[name])
        if unit != units[name]:
            raise ValueError(f"{p}: field {name!r} is in {unit!r}; this version expects {units[name]!r}")
        v = entry["value"]
        values[name] = math.inf if v == "inf" else v
        if "interval" in entry:
            raw[name] = entry["interval"]
    try:
        params = AeroParams(**values)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None
    return params, {k: _check_interval(k, iv, getattr(params, k), p) for k, iv in raw.items()}


@functools.cache
def field_checks() -> tuple[tuple[str, float, float, bool, str], ...]:
    """(name, lo, hi, lo_open, unit) of every AeroParams field, for validation."""
    checks = []
    for f in fields(AeroParams):
        lo, hi = f.metadata["range"]
        checks.append((f.name, float(lo), float(hi), bool(f.metadata["lo_open"]), str(f.metadata["unit"])))
    return tuple(checks)


# --------------------------------------------------------------------------
# Profiles
# --------------------------------------------------------------------------

_IDEAL = AeroParams()

#: The calibrated lab plant.  Coulomb and static friction were fitted by
#: ``halfquad identify --experiment calibrate`` so that the guide's PD
#: (kp = 43.2128, kd = 12.8045) on the lab square wave reproduces the hardware
#: run of guide Fig. 3.6 (settles at 48.3 deg: e_ss = 3.3 deg, PO = 0 %, brief
#: saturation), measured through the encoder and the gyro at the benchmark's 50 Hz.
#: Its peak time is 1.46 s, not the hardware's 1.9 s: the thrust lag and roll-off
#: that would delay the peak also keep the motors saturated for ~1 s, against the
#: guide's "only for a short instant" (``calibrate(mode="full")`` and the README).
#: Thrust lag and roll-off are therefore off (0) here; set them with ``params``.
_LAB = replace(
    _IDEAL,
    coulomb_friction=0.01098,  # N m; fitted (halfquad identify --experiment calibrate)
    static_friction=0.01462,  # N m; fitted (calibrate)
    encoder_counts=4096,  # counts/rev, Aero user manual
    gyro_noise_std=0.005,  # rad/s per sample (~0.3 deg/s incl. rotor vibration; assumed)
    gyro_bias_std=math.radians(0.5),  # rad/s, IIM-42652 zero-rate offset
)

#: Quanser's Aero 2, from Quanser's own published figures (every field's source in
#: :data:`AERO2_SOURCES`).  The sensors are the Aero 2's (4096-count yaw encoder, the
#: IIM-42652 gyro), as on ``lab``.
_AERO2 = replace(
    _LAB,
    Jy=0.02381,  # kg m^2
    Dy=0.00192,  # N m s/rad
    Kyp=-0.00319,  # N m/V
    coulomb_friction=0.0045,  # N m
    static_friction=0.0088,  # N m
    thrust_lag=0.16,  # s
)


@dataclass(frozen=True)
class Profile:
    """A named plant: its nominal parameters and, optionally, a per-episode randomisation.

    Attributes
    ----------
    name : str
        ``"ideal"``, ``"lab"``, ``"randomized"``, or a user's name.
    nominal : AeroParams
        The plant (the centre of the randomisation, if any).  Controllers are designed
        on it.
    randomization : mapping of str to (float, float), optional
        Multiplicative ranges per field (as :data:`RANDOMIZATION`); ``None`` for a
        fixed plant.
    """

    name: str
    nominal: AeroParams
    randomization: Mapping[str, tuple[float, float]] | None = None
    #: absolute ranges for randomised fields whose nominal is 0 (see :data:`ZERO_NOMINAL_RANGES`)
    zero_ranges: Mapping[str, tuple[float, float]] | None = None
    #: per-field provenance replacing the field's default source text (e.g. :data:`AERO2_SOURCES`)
    sources: Mapping[str, str] | None = None
    #: provenance of each randomisation range (e.g. :data:`AERO2_RANDOMIZATION_SOURCES`)
    randomization_sources: Mapping[str, str] | None = None
    #: the named randomised profile whose spread validates this fixed plant (see
    #: :func:`halfquad_gym.benchmark.validation_plants`); ``randomized``'s if None
    spread: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.nominal, AeroParams):
            raise ValueError(f"Profile.nominal must be an AeroParams, got {type(self.nominal).__name__}")
        for k, rng in (self.randomization or {}).items():
            if k not in _FIELD_NAMES:
                raise ValueError(f"Profile.randomization: unknown field {k!r}; valid fields: {sorted(_FIELD_NAMES)}")
            lo, hi = rng
            if not (0.0 < lo <= hi < math.inf):
                raise ValueError(f"Profile.randomization[{k!r}] = {rng!r}; allowed: 0 < lo <= hi (factors)")
        unknown = sorted(set(self.sources or {}) - _FIELD_NAMES)
        if unknown:
            raise ValueError(f"Profile.sources: unknown field(s) {unknown}; valid fields: {sorted(_FIELD_NAMES)}")
        for k, rng in (self.zero_ranges or {}).items():
            if k not in (self.randomization or {}):
                raise ValueError(f"Profile.zero_ranges[{k!r}]: the field is not randomised; add it to randomization")
            lo, hi = rng
            if not (0.0 <= lo <= hi < math.inf):
                raise ValueError(f"Profile.zero_ranges[{k!r}] = {rng!r}; allowed: 0 <= lo <= hi (absolute)")

    def describe(self) -> dict[str, dict[str, Any]]:
        """Each field's value, unit and source, with this profile's own sources where it has them."""
        desc = self.nominal.describe()
        for k, text in (self.sources or {}).items():
            desc[k]["source"] = text
        return desc

    @property
    def randomized(self) -> bool:
        """True when every episode draws a new plant."""
        return self.randomization is not None

    def ranges(self) -> dict[str, tuple[float, float]]:
        """Each randomised field's range of draws ``(lo, hi)``, in the field's unit (before :func:`sample_params`
        keeps static friction at least the Coulomb friction)."""
        rand = self.randomization or {}
        lo, hi, scale = _draw_ranges(self.nominal, rand, self.zero_ranges or {})
        return {k: (min(a * v, b * v), max(a * v, b * v)) for k, a, b, v in zip(rand, lo, hi, scale, strict=True)}

    def with_nominal(self, params: AeroParams) -> Profile:
        """The same profile around other nominal parameters."""
        return replace(self, nominal=params)

    def sample(self, rng: np.random.Generator) -> AeroParams:
        """This episode's plant: a draw around the nominal, or the nominal itself."""
        if self.randomization is None:
            return self.nominal
        return sample_params(self.nominal, rng, self.randomization, self.zero_ranges or {})

    def sample_batch(self, rng: np.random.Generator | RowDraws, n: int) -> list[AeroParams]:
        """``n`` plants with one call to ``rng`` (see :func:`sample_params_batch`)."""
        if self.randomization is None:
            return [self.nominal] * n
        return sample_params_batch(self.nominal, rng, n, self.randomization, self.zero_ranges or {})


_FIELD_NAMES = frozenset(f.name for f in fields(AeroParams))

PROFILES: dict[str, Profile] = {
    "ideal": Profile("ideal", _IDEAL),
    "lab": Profile("lab", _LAB),
    "aero2": Profile("aero2", _AERO2, sources=AERO2_SOURCES, spread="aero2-randomized"),
    "randomized": Profile(
        "randomized", _LAB, RANDOMIZATION, ZERO_NOMINAL_RANGES, randomization_sources=RANDOMIZATION_SOURCES
    ),
    "aero2-randomized": Profile(
        "aero2-randomized",
        _AERO2,
        AERO2_RANDOMIZATION,
        sources=AERO2_SOURCES,
        randomization_sources=AERO2_RANDOMIZATION_SOURCES,
    ),
}


def is_profile_file(name: Any) -> bool:
    """True for a string or path naming a profile file (ending in ``.json``)."""
    return isinstance(name, (str, os.PathLike)) and os.fspath(name).lower().endswith(".json")


def get_profile(name: str | os.PathLike[str] | Profile) -> Profile:
    """A named profile, or a fixed plant from a profile file (a :class:`Profile` is returned as it is).

    Parameters
    ----------
    name : str, path-like or Profile
        ``"ideal"``, ``"lab"``, ``"randomized"`` (whose nominal values are ``lab``'s),
        ``"aero2"`` or ``"aero2-randomized"`` (around ``aero2``), or the path of a ``*.json``
        file written by :meth:`AeroParams.save`; the
        profile is then named after the file.

    Examples
    --------
    >>> get_profile("aero2").nominal.thrust_lag  # the Aero 2's rotor lag, s
    0.16
    >>> get_profile("randomized").randomized, get_profile("lab").randomized
    (True, False)

    Returns
    -------
    Profile
    """
    if isinstance(name, Profile):
        return name
    if is_profile_file(name):
        path = os.fspath(name)
        params, intervals = _read_profile_file(path)
        if not intervals:
            return Profile(os.path.basename(path), params)
        return Profile(os.path.basename(path), params, *randomization_from_intervals(params, intervals))
    if not isinstance(name, str) or name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; valid profiles: {sorted(PROFILES)} or a *.json profile file")
    return PROFILES[name]


#: an interval reaching linear thrust (a roll-off voltage of infinity) is drawn up to this factor
ROLLOFF_OPEN_FACTOR = 10.0
#: the smallest factor drawn (an interval reaching 0 in a field that must stay positive)
MIN_FACTOR = 1e-3


def randomization_from_intervals(
    nominal: AeroParams, intervals: Mapping[str, tuple[float, float]]
) -> tuple[dict[str, tuple[float, float]], dict[str, tuple[float, float]]]:
    """The randomisation that draws each field uniformly within its interval.

    Returns ``(randomization, zero_ranges)`` for :class:`Profile`: the interval as
    factors of the nominal value; where the nominal is 0 (e.g. no rotor lag identified,
    up to a few ms), the interval itself as an absolute range.  A field with an empty
    interval (``lo == hi``) is not randomised.  A roll-off interval open towards linear
    thrust (``hi`` infinite) is drawn up to :data:`ROLLOFF_OPEN_FACTOR` times the
    nominal, which is nearly linear over +/-24 V; a factor never goes below
    :data:`MIN_FACTOR`.
    """
    rand: dict[str, tuple[float, float]] = {}
    zero: dict[str, tuple[float, float]] = {}
    for k, (lo, hi) in intervals.items():
        if k not in _FIELD_NAMES:
            raise ValueError(f"intervals: unknown field {k!r}; valid fields: {sorted(_FIELD_NAMES)}")
        v = float(getattr(nominal, k))
        lo, hi = _check_interval(k, (lo, hi), v, "intervals")
        if lo == hi:
            continue
        if v == 0.0:
            if math.isinf(hi):
                continue  # a roll-off of 0 is linear already
            rand[k], zero[k] = (1.0, 1.0), (lo, hi)
            continue
        hi_f = ROLLOFF_OPEN_FACTOR if math.isinf(hi) else hi / v
        a, b = sorted((lo / v, hi_f))
        rand[k] = (max(a, MIN_FACTOR), max(b, MIN_FACTOR))
    return rand, zero


def _draw_ranges(
    nominal: AeroParams,
    randomization: Mapping[str, tuple[float, float]],
    zero_ranges: Mapping[str, tuple[float, float]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per randomised field: the low and high ends of its uniform draw, and the scale it multiplies.

    A factor range multiplies the nominal value; a field with a nominal 0 and an
    absolute range is drawn in that range (scale 1).
    """
    lo, hi, scale = [], [], []
    for k, (a, b) in randomization.items():
        v = getattr(nominal, k)
        if v == 0.0 and k in zero_ranges:
            a, b = zero_ranges[k]
            v = 1.0
        lo.append(a)
        hi.append(b)
        scale.append(v)
    return np.array(lo, dtype=float), np.array(hi, dtype=float), np.array(scale, dtype=float)


def _legal(draws: dict[str, Any], nominal: AeroParams) -> dict[str, Any]:
    """Static friction at least the Coulomb friction; lags too short to be lags are none."""
    fc = draws.get("coulomb_friction", nominal.coulomb_friction)
    draws["static_friction"] = np.maximum(draws.get("static_friction", nominal.static_friction), fc)
    if "thrust_lag" in draws:
        draws["thrust_lag"] = np.where(draws["thrust_lag"] < MIN_LAG, 0.0, draws["thrust_lag"])
    return draws


def sample_params(
    nominal: AeroParams,
    rng: np.random.Generator,
    randomization: Mapping[str, tuple[float, float]] = RANDOMIZATION,
    zero_ranges: Mapping[str, tuple[float, float]] = ZERO_NOMINAL_RANGES,
) -> AeroParams:
    """Draw one randomized plant around ``nominal`` (see :data:`RANDOMIZATION`).

    Each field in ``randomization`` is its nominal value times a uniform factor, or, if
    its nominal is 0 and ``zero_ranges`` has it, uniform in that absolute range.  Static
    friction is kept at least equal to the Coulomb friction, and a lag below
    :data:`MIN_LAG` is none.

    Parameters
    ----------
    nominal : AeroParams
        Centre of the randomisation.
    rng : numpy.random.Generator
        The only source of randomness.
    randomization : mapping of str to (float, float)
        Factor range per field.

    Returns
    -------
    AeroParams
    """
    return sample_params_batch(nominal, rng, 1, randomization, zero_ranges)[0]


def sample_params_batch(
    nominal: AeroParams,
    rng: np.random.Generator | RowDraws,
    n: int,
    randomization: Mapping[str, tuple[float, float]] = RANDOMIZATION,
    zero_ranges: Mapping[str, tuple[float, float]] = ZERO_NOMINAL_RANGES,
) -> list[AeroParams]:
    """``n`` randomized plants around ``nominal``, drawn with one call to ``rng`` (row ``i``'s draws
    first by row: with :class:`~halfquad_gym.streams.RowDraws`, plant ``i`` comes from episode ``i``'s
    stream alone).  :func:`sample_params` is this with ``n = 1``.
    """
    lo, hi, scale = _draw_ranges(nominal, randomization, zero_ranges)
    values = rng.uniform(lo, hi, size=(n, len(randomization))) * scale
    cols = _legal(dict(zip(randomization, values.T, strict=True)), nominal)
    cols = {k: np.broadcast_to(v, (n,)) for k, v in cols.items()}
    rows = zip(*(c.tolist() for c in cols.values()), strict=True)
    return [replace(nominal, **dict(zip(cols, r, strict=True))) for r in rows]


def validate_dt(dt: float) -> float:
    """Check a control period, s, against :data:`DT_RANGE` and return it as float.

    A string or a bool is refused, as actions are: ``dt="0.02"`` is a mistake, not a period.
    """
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise ValueError(
            f"dt must be a number of seconds (int or float) in {list(DT_RANGE)}, got {dt!r} ({type(dt).__name__})"
        )
    value = float(dt)
    if not (DT_RANGE[0] <= value <= DT_RANGE[1]):
        raise ValueError(f"dt={dt!r} s is out of range; allowed [{DT_RANGE[0]}, {DT_RANGE[1]}] s")
    return value
