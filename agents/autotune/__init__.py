"""``halfquad autotune``: the whole loop on the Aero at hand, from plugging in to controllers at spec, with a report.

The stages, in order (:data:`~agents.autotune.loop.STAGES`):

1. ``check``: the wiring check (``halfquad check``), writing ``aero.json``; a fault stops
   the loop before anything moves beyond the check's own pulses.
2. ``identify``: the sized experiments with bootstrap intervals (``halfquad identify
   --experiment all``), writing ``profile.json`` (a randomised profile: each identified
   field within its interval), ``identify.json``, ``fit.png`` and the traces.
3. ``design``: LQI and MPC on the identified, lag-aware model, with their margins
   (:func:`baselines.analysis.design_summary`), into ``designs.json``.
4. ``train``: an agent on the identified profile (``halfquad train``), from the shipped
   agent of the nearer Aero (:func:`~agents.autotune.agent.training_plan`), into ``train/``.
5. ``simulate``: every controller on the protocol in simulation, on the identified
   profile, and its ``lab_square`` on the identified nominal plant, into ``sim/``.
6. ``device``: every controller on the device on ``lab_square`` (20 s) with the safety
   stops on (``halfquad run --hardware``), into ``runs/``; on a simulated card each run
   is also scored from the card's true yaw (:mod:`agents.autotune.scoring`).
7. ``report``: ``report.json`` and ``report.html`` (:mod:`agents.autotune.report`).

:mod:`agents.autotune.loop` runs them and keeps what each found in the output folder, so
that an interrupted loop resumes at the stage it stopped in (``--resume DIR``).
"""

from __future__ import annotations

from agents.autotune.loop import STAGES, Autotune, StageFailed

__all__ = ["STAGES", "Autotune", "StageFailed"]
