"""The words the console uses for a plan's result, shared by ``run``, ``run-all`` and
``evaluate``: EE in Mbit/J, feasible or infeasible (SPEC 10), shares that never round a
value below 1 up to 100 %."""

from __future__ import annotations

import math


def pct_text(share: float, decimals: int = 1) -> str:
    """``share`` (in [0, 1]) as a percentage with ``decimals`` decimals, with more where
    rounding would hide that it is not 1 or not 0: 0.9996 is "99.96 %", never "100.0 %",
    and 1e-5 is "0.001 %", never "0.0 %". Exactly 1 is "100 %" and exactly 0 is "0 %"."""
    share = float(share)
    if not math.isfinite(share):
        return f"{share} %"
    if share in (0.0, 1.0):
        return f"{100 * share:.0f} %"
    pct = min(100.0 * share, math.nextafter(100.0, 0.0)) if share < 1.0 else 100.0 * share
    for d in range(decimals, 10):
        text = f"{pct:.{d}f}"
        if 0.0 < float(text) < 100.0:
            return f"{text} %"
    return f"{pct!r} %"  # the shortest text that reads back as this float


def result_words(metrics: dict) -> str:
    """ "EE 5.0094 Mbit/J, infeasible (16 rate violations), coverage 99.96 %, unsafe slots
    0 %[, INVALID]" from a plan's summary metrics (:meth:`uavbench.evaluator.Metrics.summary`)."""
    feasible = bool(metrics.get("feasible"))
    words = f"EE {metrics['ee'] / 1e6:.4f} Mbit/J, {'feasible' if feasible else 'infeasible'}"
    if not feasible:
        why = _infeasible_why(metrics)
        words += f" ({why})" if why else ""
    words += (
        f", coverage {pct_text(metrics['coverage'])}"
        f", unsafe slots {pct_text(metrics['safety_violation_pct'] / 100)}"
    )
    unavoidable = int(metrics.get("unavoidable_slots") or 0)
    if unavoidable:
        words += f" ({unavoidable} unavoidable)"
    return words + ("" if metrics.get("valid", True) else ", INVALID")


def _infeasible_why(m: dict) -> str:
    """What makes a plan infeasible, as counts: rate violations (user-slots) and unsafe
    slots (the avoidable ones of each, SPEC 11), dynamics violations (UAV-slots)."""
    parts = []
    avoidable = int(m.get("safety_violation_slots") or 0) - int(m.get("unavoidable_slots") or 0)
    excused = int(m.get("unavoidable_rate_violations") or 0)
    counts = {
        "rate_violations": int(m.get("rate_violations") or 0) - excused,
        "avoidable_slots": avoidable,
    }
    for key, noun in (
        ("rate_violations", "avoidable rate violation" if excused else "rate violation"),
        (
            "avoidable_slots",
            "avoidable unsafe slot" if m.get("unavoidable_slots") else "unsafe slot",
        ),
        ("dynamics_violations", "dynamics violation"),
    ):
        n = counts[key] if key in counts else int(m.get(key) or 0)
        if n:
            parts.append(f"{n} {noun}{'' if n == 1 else 's'}")
    return ", ".join(parts)


_UNITS = {
    "ee": lambda v: f"{v / 1e6:.6g} Mbit/J",
    "coverage": pct_text,
    "safety_violation_pct": lambda v: pct_text(v / 100),
    "rate_violation_pct": lambda v: pct_text(v / 100),
    "worst_rate_bps": lambda v: f"{v:.6g} bit/s",
    "max_accel_mps2": lambda v: f"{v:.6g} m/s^2",
    "max_heading_change_deg": lambda v: f"{v:.6g} deg",
}
_PER_UAV = ("speed_violations", "power_violations", "accel_violations", "dynamics_violations")
_COUNTED = {
    "rate_violations": "user-slots",
    "unavoidable_rate_violations": "user-slots",
    **dict.fromkeys(_PER_UAV, "UAV-slots"),
}


def metric_texts(metrics: dict) -> dict:
    """Every summary metric with its unit, as ``evaluate`` prints them: EE in Mbit/J,
    shares by :func:`pct_text`, counts in slots, user-slots or UAV-slots."""
    shown = {}
    for key, value in metrics.items():
        if key in _UNITS:
            value = _UNITS[key](value)
        elif key in _COUNTED or key.endswith("_slots"):
            value = f"{value} {_COUNTED.get(key, 'slots')}"
        shown[key] = value
    return shown
