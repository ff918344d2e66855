"""The named profiles' figures that are data, each with where it comes from.

The ``aero2`` profile's sources, and the ranges of ``randomized`` and ``aero2-randomized``
with theirs; :mod:`halfquad_gym.params` builds the profiles from them (and re-exports
these names).
"""

from __future__ import annotations

__all__ = [
    "AERO2_SOURCES",
    "RANDOMIZATION",
    "ZERO_NOMINAL_RANGES",
    "RANDOMIZATION_SOURCES",
    "AERO2_RANDOMIZATION",
    "AERO2_RANDOMIZATION_SOURCES",
]

#: Where each ``aero2`` value comes from (Quanser's public Aero 2 material; the lab reference).
AERO2_SOURCES: dict[str, str] = {
    "Jy": "Quanser Aero 2, CAD: 5_research/aero2/simulink/2dof_heli_PD/aero2_parameters.m (0.02381; user manual "
    "0.0238)",
    "Dy": "Quanser Aero 2, identified: 5_research/aero2/simulink/2dof_heli_PD/aero2_parameters_id.m",
    "Kyp": "Quanser Aero 2, identified: aero2_parameters_id.m (cross-torque gain of the pitch rotor)",
    "coulomb_friction": "Aero 2 yaw decay after a 20 V pulse is almost linear: about 0.004 to 0.005 N m Coulomb "
    "(public Aero 2 identification; lab reference)",
    "static_friction": "Aero 2 identification with static 0.0088 N m (lab reference, public Aero 2 measurements)",
    "thrust_lag": "Aero 2 rotor speed time constant 0.152 to 0.165 s (courseware); 63 % of a 10 V step in 0.154 s "
    "up, 0.175 s down (lab reference); thrust follows rotor speed",
    "voltage_limit": "Aero 2 user manual: +/-24 V maximum (+/-18 V recommended)",
    "encoder_counts": "Aero 2 user manual: yaw encoder 4096 counts/rev",
    "gyro_noise_std": "TDK IIM-42652 (the Aero 2's IMU) plus rotor vibration: as lab (assumed)",
    "gyro_bias_std": "TDK IIM-42652 zero-rate offset +/-0.5 deg/s: as lab",
    "gyro_range": "TDK IIM-42652: +/-500 deg/s",
    "velocity_window": "0: the yaw rate from the IMU's gyro, as lab (a card's encoder velocity, which Quanser's driver "
    "reads, is modelled where identify measures it on the card)",
    "thrust_rolloff": "none identified: linear thrust (0)",
    "voltage_deadzone": "none identified (0)",
}

#: Domain randomisation of the ``randomized`` profile: each entry is a
#: multiplicative factor drawn uniformly in ``[lo, hi]`` around the ``lab`` value
#: at every reset.  A field whose nominal value is 0 (``lab`` has no rotor lag and no
#: dead zone) is drawn instead over the absolute range of :data:`ZERO_NOMINAL_RANGES`,
#: where it has one (a factor would leave it at 0).  The gyro bias itself is drawn at
#: every reset on every profile with ``gyro_bias_std``; ``randomized`` scales that std
#: as well.  :data:`RANDOMIZATION_SOURCES` says where each range comes from.
RANDOMIZATION: dict[str, tuple[float, float]] = {
    "Jy": (0.9, 1.1),
    "Dy": (0.75, 1.25),
    "Kyp": (0.85, 1.15),
    "coulomb_friction": (0.6, 1.4),
    "static_friction": (0.6, 1.4),
    "thrust_lag": (0.7, 1.3),
    "thrust_rolloff": (0.8, 1.2),
    "gyro_bias_std": (0.5, 2.0),
    "voltage_deadzone": (0.5, 1.5),
}

#: Absolute ranges (in the field's unit) for randomised fields whose nominal is 0.
ZERO_NOMINAL_RANGES: dict[str, tuple[float, float]] = {
    "thrust_lag": (0.0, 0.05),  # s
    "voltage_deadzone": (0.0, 0.5),  # V
}

#: Where each randomisation range comes from.
RANDOMIZATION_SOURCES: dict[str, str] = {
    "Jy": "+/-10 %: the geometric estimate's masses and lengths (quanser_aero_parameters.m), no measurement",
    "Dy": "+/-25 %: the guide's free-decay tau = 1.00 s read off a noisy scope trace, and unit-to-unit spread",
    "Kyp": "+/-15 %: the guide's step test (2.2.3) reads Kyp at one instant; rotor-to-rotor spread",
    "coulomb_friction": "+/-40 %: fitted to one published run (guide Fig. 3.6) by halfquad identify --experiment "
    "calibrate; bearings vary with wear and temperature",
    "static_friction": "+/-40 %: as coulomb_friction (kept >= it)",
    "thrust_lag": "0 to 0.05 s where the nominal is 0: rotor speed on an Aero 1 reaches 63 % of a step in about "
    "0.05 s; else +/-30 %",
    "thrust_rolloff": "+/-20 % of a nonzero roll-off voltage (0, linear thrust, stays 0): assumed",
    "gyro_bias_std": "x0.5 to x2: the IIM-42652 zero-rate offset, +/-0.5 deg/s typical, varies part to part",
    "voltage_deadzone": "0 to 0.5 V where the nominal is 0 (amplifier and motor dead band): assumed, not measured; "
    "else +/-50 %",
}


#: Randomisation of ``aero2-randomized``: factors around the ``aero2`` values, spanning the
#: absolute ranges of the public Aero 2 figures (in the comments; sources in
#: :data:`AERO2_RANDOMIZATION_SOURCES`).
AERO2_RANDOMIZATION: dict[str, tuple[float, float]] = {
    "thrust_lag": (0.13 / 0.16, 0.19 / 0.16),  # 0.13 to 0.19 s
    "Dy": (0.001 / 0.00192, 0.0061 / 0.00192),  # 0.001 to 0.0061 N m s/rad
    "coulomb_friction": (0.0035 / 0.0045, 0.005 / 0.0045),  # 0.0035 to 0.005 N m
    "static_friction": (0.006 / 0.0088, 0.0095 / 0.0088),  # 0.006 to 0.0095 N m
    "Kyp": (0.85, 1.15),  # +/-15 %
}

#: Where each ``aero2-randomized`` range comes from (public Aero 2 material; the lab reference).
AERO2_RANDOMIZATION_SOURCES: dict[str, str] = {
    "thrust_lag": "0.13 to 0.19 s: Aero 2 rotor time constant 0.152 to 0.165 s (courseware), 0.154 s up and "
    "0.175 s down on 10 V steps (lab reference), widened for unit-to-unit spread",
    "Dy": "0.001 to 0.0061 N m s/rad: 0.00192 identified (aero2_parameters_id.m), 'well under 0.001' in one public "
    "identification and 0.0061 in another (lab reference)",
    "coulomb_friction": "0.0035 to 0.005 N m: about 0.004 to 0.005 N m from an almost linear yaw decay, 0.0035 N m in "
    "another public identification (lab reference)",
    "static_friction": "0.006 to 0.0095 N m: 0.0088 N m identified (lab reference), with unit-to-unit spread "
    "(assumed); kept at least the Coulomb friction",
    "Kyp": "+/-15 %: rotor-to-rotor spread of the thrust gain, as on randomized",
}
