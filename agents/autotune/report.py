"""The loop's lab report: ``report.json`` (the data) and ``report.html`` (one self-contained page).

The page holds, in order: the verdict of every controller; the wiring check; the
identified values with their intervals, beside the lab guide's (Aero 1) and Quanser's
(Aero 2) figures, and the fit's figure; each design's gains, poles and margins; each
controller's ``lab_square`` in simulation above the same on the device, in the style of
the lab guide's figures; the scorecard against the lab's specs; and the time each stage
took.  Its figures are embedded (base64 PNG), so the page is one file a student can hand in.
"""

from __future__ import annotations

import base64
import datetime
import html
import math
from pathlib import Path
from typing import Any

from halfquad_gym.fileio import atomic_write_text, read_json, to_json

__all__ = ["build_report", "write_report", "REPORT_FORMAT", "IDENTIFIED_FIELDS"]

#: the format of report.json
REPORT_FORMAT = 1
#: the fields the report tabulates, in its order
IDENTIFIED_FIELDS = ("Dy", "Kyp", "thrust_lag", "coulomb_friction", "static_friction", "velocity_window", "Jy")

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 900px; margin: 2em auto; padding: 0 1em; color: #222;
       line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #0a6b1f; font-weight: 600; } .fail { color: #b00020; font-weight: 600; }
img { max-width: 100%; height: auto; display: block; margin: 0.6em 0; }
p.note { color: #555; font-size: 0.92em; }
code { background: #f5f5f5; padding: 0 0.2em; }
"""


def _read(path: Path) -> Any:
    return read_json(path, "autotune result file") if path.is_file() else None


def _num(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}"


def build_report(loop: Any) -> dict[str, Any]:
    """``report.json``'s data from the loop's folder (every stage before ``report`` done)."""
    import halfquad_gym
    from halfquad_gym.metrics import LAB_SPECS
    from halfquad_gym.params import get_profile

    out = Path(loop.out)
    check = _read(out / "check.json") or {}
    fields = (_read(out / "profile.json") or {}).get("fields", {})
    guide, quanser = get_profile("lab").nominal, get_profile("aero2").nominal
    identified = {}
    for f in IDENTIFIED_FIELDS:
        d = fields.get(f, {})
        identified[f] = {
            "value": d.get("value"),
            "interval": d.get("interval"),
            "unit": d.get("unit", ""),
            "source": d.get("source", ""),
            "guide_aero1": getattr(guide, f),
            "quanser_aero2": getattr(quanser, f),
        }
    boot = (_read(out / "identify.json") or {}).get("bootstrap", {})
    per_inertia = {}
    if identified["Jy"]["value"]:
        for f, unit in (("Dy", "1/s"), ("Kyp", "rad/(V s^2)"), ("coulomb_friction", "rad/s^2")):
            per_inertia[f"{f}/Jy ({unit})"] = {
                "identified": identified[f]["value"] / identified["Jy"]["value"],
                "guide_aero1": getattr(guide, f) / guide.Jy,
                "quanser_aero2": getattr(quanser, f) / quanser.Jy,
            }
    device = loop.stages.get("device", {}).get("runs", {})
    runs = [{"name": name, **entry} for name, entry in device.items()]
    return {
        "format": REPORT_FORMAT,
        "generated": datetime.date.today().isoformat(),
        "halfquad_gym": halfquad_gym.__version__,
        "card": loop.settings["card"],
        "simulated_card": loop.simulated,
        "specs": dict(LAB_SPECS.__dict__),
        "wiring": check,
        "identified": {
            "base_profile": loop.stages.get("identify", {}).get("base_profile"),
            "fields": identified,
            "per_inertia": per_inertia,
            "residual_ratio": boot.get("residual_ratio", {}),
            "model_mismatch": boot.get("model_mismatch", []),
            "figure": "fit.png",
        },
        "designs": _read(out / "designs.json") or {},
        "training": {k: v for k, v in loop.stages.get("train", {}).items() if k != "done"},
        "simulation": loop.stages.get("simulate", {}).get("scores", {}),
        "device_runs": runs,
        "stages_s": {s: loop.stages[s]["seconds"] for s in loop.stages if "seconds" in loop.stages[s]},
    }


def _figures(loop: Any, data: dict[str, Any]) -> dict[str, Path]:
    """Each controller's ``lab_square`` in simulation above the device's, as ``figures/NAME.png``."""
    from agents.autotune.scoring import score_trace
    from halfquad_gym.params import get_profile
    from halfquad_gym.plots import plot_sim_and_device
    from halfquad_gym.traces import load_csv

    out = Path(loop.out)
    params = get_profile(str(out / "profile.json")).nominal
    figs: dict[str, Path] = {}
    (out / "figures").mkdir(exist_ok=True)

    for run in data["device_runs"]:
        name = run["name"]
        sim_csv, dev_csv = out / "sim" / f"{name}_lab_square.csv", out / run["csv"]
        if not (sim_csv.is_file() and dev_csv.is_file() and run.get("completed")):
            continue
        sim = score_trace(load_csv(sim_csv), params, name, "simulation")
        dev = score_trace(load_csv(dev_csv), params, name, "device")
        if sim.records and dev.records:
            figs[name] = out / "figures" / f"{name}.png"
            plot_sim_and_device(sim, dev, figs[name], title=f"{name}: lab_square, the identified model and the device")
    return figs


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _table(head: list[str], rows: list[list[str]], numeric: set[int] | None = None) -> str:
    numeric = numeric or set()
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = []
    for r in rows:
        cells = "".join(f'<td class="num">{c}</td>' if i in numeric else f"<td>{c}</td>" for i, c in enumerate(r))
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead><tr>{th}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _gain_margin(g: Any) -> str:
    """As ``halfquad design`` says it: ``inf`` (JSON's null), a factor, or how far the gain may drop."""
    if g is None or math.isinf(float(g)):
        return "inf (no phase crossover)"
    g = float(g)
    db = 20 * math.log10(g)
    return f"{g:.3g} ({db:.1f} dB)" if g >= 1 else f"down to {g:.3g} of the design ({db:.1f} dB)"


def _verdict(ok: Any) -> str:
    if ok is None:
        return "-"
    return '<span class="pass">pass</span>' if ok else '<span class="fail">FAIL</span>'


def _html(data: dict[str, Any], figs: dict[str, Path], fit: Path | None) -> str:
    e = html.escape
    specs = data["specs"]
    parts = [f"<h1>The Aero, tuned: {'a simulated card' if data['simulated_card'] else 'the device'}</h1>"]
    parts.append(
        f"<p>halfquad autotune, {e(data['generated'])}, halfquad_gym {e(data['halfquad_gym'])}. The lab's specs: "
        f"e_ss &le; {specs['steady_state_error_deg']:g} deg, t_p &le; {specs['peak_time_s']:g} s, "
        f"PO &le; {specs['overshoot_pct']:g} %, |u| &le; {specs['voltage_limit']:g} V.</p>"
    )
    runs = data["device_runs"]
    true_col = any("true_yaw" in r for r in runs)
    head = ["controller", "simulation: protocol", "device: lab_square"] + (["card's true yaw"] if true_col else [])
    rows = []
    for r in runs:
        sim = data["simulation"].get(r["name"], {})
        row = [e(r["name"]), f"{sim.get('passed', '-')}/{sim.get('tests', '-')}"]
        row.append(_verdict(r["passed"]) if r.get("completed") else '<span class="fail">stopped</span>')
        if true_col:
            row.append(_verdict(r.get("true_yaw", {}).get("passed")))
        rows.append(row)
    parts += ["<h2>1. Verdict</h2>", _table(head, rows)]
    passed = sum(bool(r["passed"]) for r in runs)
    parts.append(f"<p>{passed} of {len(runs)} device runs meet every spec.</p>")

    w = data["wiring"]
    parts.append("<h2>2. The wiring check</h2>")
    parts.append(f"<p>Result: {_verdict(w.get('ok'))}. Faults: {len(w.get('faults', []))}.</p>")
    pulses = w.get("pulses", {})
    if pulses:
        rows = [
            [
                f"{sign}{pulses.get('volts', 0):g} V",
                _num(pulses.get(f"{sign}moved_deg"), 4),
                _num(pulses.get(f"{sign}peak_rate_deg"), 4),
            ]
            for sign in ("+", "-")
        ]
        parts.append(_table(["pulse", "yaw moved (deg)", "peak rate (deg/s)"], rows, {1, 2}))
    rates = w.get("rates", {})
    if rates:
        rows = [
            [e(c), f"{r['gain']:+.3f}", f"{r['correlation']:+.3f}", "yes" if r["follows"] else "no"]
            for c, r in rates.items()
        ]
        parts.append(_table(["rate channel", "gain vs encoder", "correlation", "follows"], rows, {1, 2}))
    for n in w.get("notes", []):
        parts.append(f'<p class="note">Note: {e(n)}</p>')

    ident = data["identified"]
    parts.append("<h2>3. Identification</h2>")
    parts.append(
        f"<p>Starting from the profile <code>{e(str(ident['base_profile']))}</code> (its Jy is kept: the "
        "experiments cannot separate it from Dy and Kyp, and the designs use their ratios to it).</p>"
    )
    rows = []
    for f, d in ident["fields"].items():
        iv = d.get("interval")
        rows.append(
            [
                f"<code>{e(f)}</code>",
                _num(d["value"]),
                f"[{_num(iv[0])}, {_num(iv[1])}]" if iv else "-",
                _num(d["guide_aero1"]),
                _num(d["quanser_aero2"]),
                e(d["unit"]),
            ]
        )
    parts.append(
        _table(["field", "identified", "95 % interval", "guide (Aero 1)", "Quanser (Aero 2)", "unit"], rows, {1, 3, 4})
    )
    per = ident.get("per_inertia", {})
    if per:
        rows = [[e(k), _num(v["identified"]), _num(v["guide_aero1"]), _num(v["quanser_aero2"])] for k, v in per.items()]
        parts.append("<p>What the designs use, per unit inertia (these compare across Aeros whatever Jy is kept):</p>")
        parts.append(_table(["ratio", "identified", "guide (Aero 1)", "Quanser (Aero 2)"], rows, {1, 2, 3}))
    ratios = ident.get("residual_ratio", {})
    if ratios:
        txt = ", ".join(f"{e(k)} {v:.2f}" for k, v in ratios.items())
        parts.append(f'<p class="note">Residual ratio (about 1: the model explains the recordings): {txt}.</p>')
    if fit is not None and fit.is_file():
        parts.append(_img(fit, "the fit: recorded rates and the identified model's"))

    parts.append("<h2>4. The designs</h2>")
    for name, d in data["designs"].items():
        m = d["margins"]
        poles = ", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" if abs(p[1]) > 1e-12 else f"{p[0]:.4g}" for p in d["poles"])
        rows = [
            ["states", e(", ".join(d["states"]))],
            ["Q (diagonal), R", f"{', '.join(_num(q) for q in d['Q'])}; {_num(d['R'])}"],
            ["K (u = -K x)", ", ".join(_num(k) for k in d["K"])],
            [f"closed-loop poles, {e(d['poles_domain'])}", poles],
            ["gain margin", _gain_margin(m["gain"])],
            ["phase margin", f"{m['phase_deg']:.1f} deg at {_num(m['crossover_rad_s'], 3)} rad/s"],
            ["delay margin", f"{m['delay_s']:.3f} s"],
        ]
        if "predicted_step" in d:
            s = d["predicted_step"]
            rows.append(["predicted step (linear)", f"PO {s['overshoot_pct']:.1f} %, t_p {s['peak_time_s']:.2f} s"])
        parts += [f"<h3>{e(name.upper())}</h3>", _table(["quantity", name.upper()], rows)]
    tr = data.get("training", {})
    if tr:
        parts.append("<h3>The agent</h3>")
        start = f"fine-tuned from <code>{e(str(tr.get('init')))}</code>" if tr.get("init") else "trained from scratch"
        parts.append(
            f"<p>{e(str(tr.get('algo', '')).upper())} on {e(str(tr.get('engine', '')))}, {start} on the identified "
            f"profile (each episode a plant drawn within the intervals), picked on validation: "
            f"<code>{e(str(tr.get('agent')))}</code>.</p>"
        )

    parts.append("<h2>5. Step responses</h2>")
    parts.append(
        "<p>Each controller on <code>lab_square</code>: on the identified model above, on the device below.</p>"
    )
    for name, path in figs.items():
        parts += [f"<h3>{e(name)}</h3>", _img(path, f"{name}: simulation and device")]

    parts.append("<h2>6. The scorecard: the device runs against the specs</h2>")
    rows = []
    for r in runs:
        for label, m in (
            (r["name"], r.get("metrics")),
            (f"{r['name']} (true yaw)", r.get("true_yaw", {}).get("metrics")),
        ):
            if not m:
                continue
            rows.append(
                [
                    e(label),
                    _num(m["peak_time_s"], 3),
                    _num(m["overshoot_pct"], 3),
                    _num(m["steady_state_error_deg"], 3),
                    _num(m["max_abs_voltage"], 3),
                    _verdict(m["passed"]),
                ]
            )
    parts.append(_table(["run", "t_p (s)", "PO (%)", "e_ss (deg)", "max |u| (V)", "specs"], rows, {1, 2, 3, 4}))
    stopped = [r["name"] for r in runs if not r.get("completed")]
    if stopped:
        parts.append(f'<p class="note">Stopped by a safety stop: {e(", ".join(stopped))} (outputs at 0 V).</p>')

    parts.append("<h2>7. Time by stage</h2>")
    st = data["stages_s"]
    rows = [[e(s), f"{v:.1f}"] for s, v in st.items()] + [["total", f"{sum(st.values()):.1f}"]]
    parts.append(_table(["stage", "wall time (s)"], rows, {1}))
    body = "\n".join(parts)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>halfquad autotune report</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n"
    )


def write_report(loop: Any) -> dict[str, Any]:
    """Write ``report.json``, ``report.html`` and ``figures/`` into the loop's folder; the report's data."""
    out = Path(loop.out)
    data = build_report(loop)
    figs = _figures(loop, data)
    data["figures"] = {k: str(p.relative_to(out)) for k, p in figs.items()}
    atomic_write_text(out / "report.json", to_json(data))
    atomic_write_text(out / "report.html", _html(data, figs, out / "fit.png"))
    return data
