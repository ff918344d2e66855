"""Step-response figures in the style of the lab guide (Figs. 3.3 and 3.6).

Reference and yaw in degrees over time, the motor voltage below, and the scored step
annotated with t_p, PO and e_ss.  Uses matplotlib's Agg backend, so it works headless;
files are written atomically.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .benchmark import Scorecard
from .deprecation import renamed
from .fileio import atomic_path
from .metrics import LAB_SPECS, spec_text

__all__ = ["plot_step_response", "plot_overlay", "plot_suite", "plot_limit_ratio", "plot_sim_and_device"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(height: float = 6.0) -> tuple[Any, Any, Any, Any]:
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8.5, height), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    return plt, fig, ax1, ax2


def _finish(plt: Any, fig: Any, ax1: Any, ax2: Any, path: str | Path, dpi: int = 110) -> None:
    """Axis labels and grid of a yaw panel and the voltage panel under it, layout, and an atomic PNG write."""
    ax1.set_ylabel("yaw (deg)")
    ax1.grid(True, alpha=0.3)
    ax2.set_ylabel("voltage (V)")
    ax2.set_xlabel("time (s)")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)


def _row(card: Scorecard, test: str, draw: int | None = None) -> int:
    for j, r in enumerate(card.records):
        if r["test"] == test and (draw is None or r.get("draw") in (None, draw)):
            return j
    raise ValueError(f"no test {test!r} in the scorecard; tests: {sorted({r['test'] for r in card.records})}")


#: line styles of the curves of an overlay, so that no curve hides another
STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))


def _title(rec: dict[str, Any]) -> str:
    return (
        f"t_p = {rec['peak_time_s']:.2f} s   PO = {spec_text('overshoot_pct', rec['overshoot_pct'])} %   "
        f"e_ss = {rec['steady_state_error_deg']:.2f} deg   sat = {rec['saturated_time_s']:.2f} s   "
        f"{'PASS' if rec['passed'] else 'FAIL'}"
    )


def _limits(ax: Any, vmax: float) -> None:
    ax.axhline(vmax, color="k", ls=":", lw=0.8, label=f"+/-{vmax:g} V limit")
    ax.axhline(-vmax, color="k", ls=":", lw=0.8)


def _band(ax: Any, rec: dict[str, Any], t_end: float) -> None:
    """The lab's steady-state band (+/-2 deg around the setpoint) over the scored window."""
    r1 = rec.get("setpoint_deg")
    if r1 is None:
        return
    e = LAB_SPECS.steady_state_error_deg
    ax.fill_between(
        [rec["step_time_s"], t_end],
        r1 - e,
        r1 + e,
        color="0.5",
        alpha=0.18,
        lw=0,
        label=f"+/-{e:g} deg band (e_ss spec)",
    )


def plot_step_response(
    card: Scorecard,
    path: str | Path,
    test: str | None = None,
    draw: int | None = None,
    overlay: Any = None,
    *,
    plant: int | None = None,
) -> None:
    """One test's response, like the guide's figures, saved as PNG at ``path``.

    Reference and yaw (deg) with the lab's +/-2 deg band and the peak marked, an inset
    on the scored step, and the voltage (V) below with its limits.  ``test`` defaults
    to ``lab_square`` where the scorecard has it, else its first record.  ``overlay``
    is another scorecard (e.g. the simulator's answer to the same reference and policy,
    ``halfquad run --compare-sim``) drawn dashed over this one.  ``draw`` picks one plant
    of a randomised profile (the first by default; ``plant`` is its name in 0.4).
    """
    if plant is not None:
        draw = renamed("plot_step_response(plant=)", "draw=", plant)
    if not card.series:
        raise ValueError("the scorecard has no time series; run the protocol with record=True")
    if not card.records:
        raise ValueError("the scorecard has no scored step to plot")
    if test is None:
        test = "lab_square" if any(r["test"] == "lab_square" for r in card.records) else card.records[0]["test"]
    j = _row(card, test, draw)
    rec = card.records[j]
    s = card.series
    t = s["t"]
    plt, fig, ax1, ax2 = _figure()
    _band(ax1, rec, float(t[-1]))
    ax1.plot(t, np.degrees(s["reference"][j]), "r--", lw=1.2, label="reference (deg)")
    ax1.plot(t, np.degrees(s["yaw"][j]), "b-", lw=1.5, label=f"yaw, {card.profile} (deg)")
    curves = [(t, np.degrees(s["yaw"][j]), {"color": "b", "ls": "-"})]
    if overlay is not None and overlay.series:
        o = overlay.series
        ax1.plot(o["t"], np.degrees(o["yaw"][0]), "m-.", lw=1.3, label=f"yaw, {overlay.profile} (deg)")
        ax2.plot(
            o["t"], o["voltage"][0], "m-.", lw=1.0, drawstyle="steps-post", label=f"voltage, {overlay.profile} (V)"
        )
        curves.append((o["t"], np.degrees(o["yaw"][0]), {"color": "m", "ls": "-."}))
    tp = rec["step_time_s"] + rec["peak_time_s"]
    ax1.plot([tp], [rec["peak_value_deg"]], "ko", ms=4, label="peak (t_p)")
    ax1.set_title(f"{card.policy} on '{card.profile}': {test}\n{_title(rec)}", fontsize=10)
    ax1.legend(loc="lower right", fontsize=8)
    _inset(ax1, rec, curves, np.degrees(s["reference"][j]), t)
    ax2.plot(t, s["voltage"][j], "g-", lw=1.2, drawstyle="steps-post", label=f"voltage, {card.profile} (V)")
    _limits(ax2, card.voltage_limit)
    ax2.legend(loc="lower right", fontsize=8)
    _finish(plt, fig, ax1, ax2, path)


def _inset(ax: Any, rec: dict[str, Any], curves: list, ref_deg: np.ndarray, t: np.ndarray) -> None:
    """A zoom on the scored step: 4 s from the step, +/-4 deg around the setpoint."""
    r1 = rec.get("setpoint_deg")
    if r1 is None:
        return
    t0 = rec["step_time_s"]
    ins = ax.inset_axes((0.06, 0.52, 0.34, 0.38))
    e = LAB_SPECS.steady_state_error_deg
    ins.fill_between([t0, t0 + 4.0], r1 - e, r1 + e, color="0.5", alpha=0.18, lw=0)
    ins.plot(t, ref_deg, "r--", lw=1.0)
    for tt, y, style in curves:
        ins.plot(tt, y, lw=1.2, **style)
    ins.plot([t0 + rec["peak_time_s"]], [rec["peak_value_deg"]], "ko", ms=3)
    ins.set_xlim(t0, t0 + 4.0)
    ins.set_ylim(r1 - 2 * e, r1 + 2 * e)
    ins.set_title("scored step (zoom)", fontsize=7)
    ins.tick_params(labelsize=7)
    ins.grid(True, alpha=0.3)


def plot_overlay(cards: Sequence[Scorecard], path: str | Path, test: str = "lab_square") -> None:
    """Overlay one test's response of several policies (``halfquad compare``), each in its own line style."""
    plt, fig, ax1, ax2 = _figure(6.5)
    curves: list = []
    first: dict[str, Any] = {}
    ref = np.zeros(0)
    for k, card in enumerate(cards):
        j = _row(card, test)
        s = card.series
        rec = card.records[j]
        if k == 0:
            _band(ax1, rec, float(s["t"][-1]))
            ax1.plot(s["t"], np.degrees(s["reference"][j]), "k--", lw=1.0, label="reference (deg)")
        style = STYLES[k % len(STYLES)]
        label = (
            f"{card.policy} (deg): t_p {rec['peak_time_s']:.2f} s, "
            f"PO {spec_text('overshoot_pct', rec['overshoot_pct'])} %, "
            f"e_ss {rec['steady_state_error_deg']:.2f} deg"
        )
        (line,) = ax1.plot(s["t"], np.degrees(s["yaw"][j]), ls=style, lw=1.4, label=label)
        ax2.plot(s["t"], s["voltage"][j], ls=style, lw=1.0, drawstyle="steps-post", label=f"{card.policy} (V)")
        curves.append((s["t"], np.degrees(s["yaw"][j]), {"color": line.get_color(), "ls": style}))
        if k == 0:
            first, ref = rec, np.degrees(s["reference"][j])
    _limits(ax2, cards[0].voltage_limit)
    _inset(ax1, first, curves, ref, cards[0].series["t"])
    ax1.set_title(f"{test} on '{cards[0].profile}'")
    ax1.legend(fontsize=7, loc="lower right")
    ax2.legend(fontsize=7, loc="lower left", ncol=3)
    _finish(plt, fig, ax1, ax2, path)


def plot_suite(
    cards: Sequence[Scorecard], path: str | Path, draw: int | None = None, *, plant: int | None = None
) -> None:
    """Every test of a suite (one panel each) with every policy's yaw on it (``halfquad compare --suite extended``).

    The reference is dashed black; on a disturbance test the grey band is the lab's
    +/-2 deg and the dotted line the disturbance's onset.  ``draw`` picks one plant of a
    randomised profile (the first by default; ``plant`` is its name in 0.4).
    """
    if plant is not None:
        draw = renamed("plot_suite(plant=)", "draw=", plant)
    if not cards or not all(c.series for c in cards):
        raise ValueError("plot_suite needs scorecards with time series (record=True)")
    tests = list(dict.fromkeys(r["test"] for r in cards[0].records))
    plt = _pyplot()
    cols = 2  # two panels a row, and one legend for all: each panel legible at a page's column width
    rows = -(-len(tests) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.1 * rows + 0.6), squeeze=False)
    e = LAB_SPECS.steady_state_error_deg
    for ax, test in zip(axes.ravel(), tests, strict=False):
        for k, card in enumerate(cards):
            j = _row(card, test, draw)
            s, rec = card.series, card.records[j]
            if k == 0:
                ax.plot(s["t"], np.degrees(s["reference"][j]), "k--", lw=1.0, label="reference")
                if "recovery_time_s" in rec:
                    ax.axhspan(-e, e, color="0.5", alpha=0.18, lw=0)
                    ax.axvline(rec["step_time_s"], color="k", ls=":", lw=0.8)
            ax.plot(s["t"], np.degrees(s["yaw"][j]), ls=STYLES[k % len(STYLES)], lw=1.2, label=card.policy)
        failed = [c.policy for c in cards if not c.records[_row(c, test, draw)]["passed"]]
        ax.set_title(f"{test}: " + (f"{', '.join(failed)} fail" if failed else "all pass"), fontsize=10)
        ax.set_xlabel("time (s)", fontsize=9)
        ax.set_ylabel("yaw (deg)", fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[len(tests) :]:
        ax.axis("off")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="upper center",
        ncol=min(len(labels), 4),
        fontsize=9,
        frameon=False,
        bbox_to_anchor=(0.5, 1.0 - 0.35 / fig.get_figheight()),
    )
    fig.suptitle(f"on '{cards[0].profile}'", fontsize=11, y=1.0 - 0.05 / fig.get_figheight())
    fig.tight_layout(rect=(0, 0, 1, 1.0 - 0.6 / fig.get_figheight()))
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def plot_limit_ratio(cards: Sequence[Scorecard], path: str | Path) -> None:
    """Each policy's peak time over the time-optimal limit on every step test (median over plants), as bars.

    1 is physics: no controller reaches the setpoint sooner (:mod:`halfquad_gym.limits`).
    """
    plt = _pyplot()
    tests = list(
        dict.fromkeys(r["test"] for r in cards[0].records if math.isfinite(r.get("peak_time_ratio", math.nan)))
    )
    width = 0.8 / max(len(cards), 1)
    fig, ax = plt.subplots(figsize=(9.0, 4.0))
    x = np.arange(len(tests))
    for k, card in enumerate(cards):
        vals = [float(np.median([r["peak_time_ratio"] for r in card.records if r["test"] == t])) for t in tests]
        ax.bar(x + (k - (len(cards) - 1) / 2) * width, vals, width, label=card.policy)
    ax.axhline(1.0, color="k", lw=1.0, label="time-optimal limit")
    ax.set_xticks(x, tests, fontsize=8)
    ax.set_ylabel("t_p / time-optimal limit")
    ax.set_title(f"How close to physics: peak time over the bang-bang limit, on '{cards[0].profile}'", fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def plot_sim_and_device(sim: Scorecard, device: Scorecard, path: str | Path, title: str = "") -> None:
    """One controller's ``lab_square`` in simulation above the same on the device, and both voltages below.

    ``sim`` and ``device`` are scorecards of one episode each, with their series
    (:func:`~halfquad_gym.benchmark.run_episode`, :func:`~halfquad_gym.benchmark.score_recording`),
    scored on their last step.  Each yaw panel has the reference, the lab's +/-2 deg band
    over the scored window, the peak and the verdict, in the style of the lab guide's
    figures; the voltage panel has both runs against the limits.
    """
    if not (sim.series and device.series and sim.records and device.records):
        raise ValueError("plot_sim_and_device needs two scorecards with a scored step and their time series")
    plt = _pyplot()
    fig, axes = plt.subplots(
        3, 1, figsize=(8.0, 7.6), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1.3]}, squeeze=True
    )
    for ax, card, where, colour in ((axes[0], sim, "in simulation", "b"), (axes[1], device, "on the device", "k")):
        s, rec = card.series, card.records[-1]
        t = s["t"]
        _band(ax, rec, float(t[-1]))
        # the reference up to its last period (at the record's last sample lab_square starts its next half)
        ax.plot(t[:-1], np.degrees(s["reference"][-1][:-1]), "r--", lw=1.2, drawstyle="steps-post", label="reference")
        ax.plot(t, np.degrees(s["yaw"][-1]), "-", color=colour, lw=1.5, label=f"yaw {where}")
        ax.plot([rec["step_time_s"] + rec["peak_time_s"]], [rec["peak_value_deg"]], "o", color="m", ms=4, label="peak")
        ax.set_title(f"{where}: {_title(rec)}", fontsize=10)
        ax.set_ylabel("yaw (deg)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    for card, label, style in ((sim, "in simulation", "b--"), (device, "on the device", "k-")):
        s = card.series
        axes[2].plot(s["t"], s["voltage"][-1], style, lw=1.0, drawstyle="steps-post", label=label)
    _limits(axes[2], device.voltage_limit)
    axes[2].legend(loc="lower right", fontsize=8, ncol=3)
    if title:
        fig.suptitle(title, fontsize=11)
    _finish(plt, fig, axes[1], axes[2], path, dpi=100)
