"""Figures (matplotlib, imported lazily so that ``import uavbench`` stays light)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..atomic import atomic_open


def _plt():
    """pyplot on the Agg backend; matplotlib (~0.5 s) loads when a figure is drawn."""
    import matplotlib  # lazy: matplotlib is heavy, and the backend is set before pyplot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: after the backend is set

    return plt


def draw_threats(ax, scenario) -> None:
    """Threat discs (filled) and their safety margin r + d_safe (dashed)."""
    from matplotlib.patches import Circle  # lazy: matplotlib, as in _plt

    for i, t in enumerate(scenario.threats):
        ax.add_patch(
            Circle(
                t.center,
                t.radius_m,
                color="tab:red",
                alpha=0.18,
                label="threat zone" if i == 0 else None,
            )
        )
        ax.add_patch(
            Circle(
                t.center,
                t.radius_m + scenario.params.d_safe_m,
                fill=False,
                ls="--",
                lw=0.8,
                color="tab:red",
                label="r + d_safe" if i == 0 else None,
            )
        )


def _frame(ax, scenario, title: str) -> None:
    x0, x1, y0, y1 = scenario.params.area_m
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)


def save(fig, path: str | Path, pdf: bool = False) -> list[Path]:
    """Save a figure as PNG (and PDF beside it); returns the written paths."""
    plt = _plt()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = [path, path.with_suffix(".pdf")] if pdf else [path]
    try:
        for out in written:  # atomically: a killed report never leaves a partial figure
            with atomic_open(out, "wb") as fh:
                fig.savefig(fh, format=out.suffix[1:], dpi=150, bbox_inches="tight")
    finally:
        plt.close(fig)
    return written


def deployment_map(
    scenario, takm_centroids, ckm_centroids, path: str | Path, pdf: bool = False
) -> list[Path]:
    """Users (coloured by their nearest TAKM centroid, which is TAKM's assignment), threat
    zones with margin, TAKM centroids and, when given, CKM centroids ((M, 2) arrays, m)."""
    plt = _plt()
    takm_centroids = np.asarray(takm_centroids, dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    draw_threats(ax, scenario)
    d2 = ((scenario.users[:, None, :] - takm_centroids[None]) ** 2).sum(axis=-1)
    ax.scatter(
        scenario.users[:, 0],
        scenario.users[:, 1],
        s=5,
        c=d2.argmin(axis=1),
        cmap="tab10",
        alpha=0.7,
        label="users (TAKM cluster)",
    )
    if ckm_centroids is not None:
        ax.scatter(
            *np.asarray(ckm_centroids, dtype=float).T, marker="x", s=90, c="k", label="CKM centroid"
        )
    ax.scatter(
        *takm_centroids.T, marker="*", s=160, c="tab:green", edgecolors="k", label="TAKM centroid"
    )
    for i, c in enumerate(takm_centroids):
        ax.annotate(f"UAV {i}", c, textcoords="offset points", xytext=(6, 6), fontsize=8)
    _frame(ax, scenario, f"{scenario.name}: K = {scenario.n_users}, M = {len(takm_centroids)}")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
    return save(fig, path, pdf)


def trajectories(scenario, plans: dict, path: str | Path, pdf: bool = False) -> list[Path]:
    """One panel per method: every UAV's path over the episode, start marked."""
    plt = _plt()
    n = max(1, len(plans))
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.2 * cols, 4.4 * rows), squeeze=False, layout="constrained"
    )
    for ax, (name, plan) in zip(axes.ravel(), plans.items(), strict=False):
        draw_threats(ax, scenario)
        ax.scatter(scenario.users[:, 0], scenario.users[:, 1], s=2, c="0.6")
        for m in range(plan.n_uavs):
            xy = plan.positions[:, m]
            ax.plot(xy[:, 0], xy[:, 1], lw=1.2)
            ax.scatter(*xy[0], marker="o", s=15, c="k")
        _frame(ax, scenario, name)
    for ax in axes.ravel()[len(plans) :]:
        ax.axis("off")
    return save(fig, path, pdf)


def learning_curves(curves: dict[str, dict], path: str | Path, pdf: bool = False) -> list[Path]:
    """Reward, EE, safety and rate violations vs episode, one line per learner run
    (``label/scenario/sN``), one colour and one legend entry per learner and scenario
    (the seeds share it), the legend below the panels."""
    plt = _plt()
    panels = [
        ("return", "episode return"),
        ("ee", "mean EE (Mbit/J)"),
        ("safety_violation_pct", "unsafe slots (%)"),
        ("rate_violation_pct", "rate violations (%)"),
    ]
    groups = list(dict.fromkeys(_without_seed(name) for name in curves))
    colour = {g: f"C{i % 10}" for i, g in enumerate(groups)}
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.4), layout="constrained")
    for ax, (key, title) in zip(axes, panels, strict=True):
        labelled = set()
        for name, c in curves.items():
            if key not in c or "episode" not in c:
                raise KeyError(f"learning curves of {name} lack {key!r} (have {sorted(c)})")
            scale = 1e-6 if key == "ee" else 1.0
            group = _without_seed(name)
            label = "_nolegend_" if group in labelled else group
            labelled.add(group)
            y = np.asarray(c[key], dtype=float) * scale
            ax.plot(c["episode"], y, lw=1, alpha=0.8, color=colour[group], label=label)
        ax.set_xlabel("episode")
        ax.set_title(title)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(groups), 6), fontsize=8)
    return save(fig, path, pdf)


def _without_seed(run_name: str) -> str:
    """``label/scenario`` of a run named ``label/scenario/sN`` (the name itself otherwise)."""
    head, _, tail = run_name.rpartition("/")
    return head if head and tail[:1] == "s" and tail[1:].isdigit() else run_name


CONVERGENCE_CURVES = {
    "ee_at_iterate": ("EE at the iterate the step starts from", "ee"),
    "surrogate_ee": ("surrogate optimum (lower bound on the position step's EE)", "ee"),
    "ee_fixed": ("EE after the iteration (fixed association)", "ee"),
    "ee_eval": ("EE after the iteration (evaluator)", "ee"),
    "predicted_gain": ("predicted EE gain of the step", "gain"),
}
"""What the optimisers' per-iteration columns (bit/J each) are, for the legend, and which
axis shows them: ``ee`` the EE axis, ``gain`` a second axis for step sizes (a gain is
orders of magnitude below the EE). Other columns go on the second axis, by name."""


def convergence(curves: dict[str, dict], path: str | Path, pdf: bool = False) -> list[Path]:
    """Per-iteration curves of the iterative solvers, a panel per run (``label/scenario/sN``):
    the EE columns in Mbit/J on the left axis, a step's predicted gain (Mbit/J) and any
    other numeric column on a right axis, integer iteration ticks from 1, one legend
    below that says what each curve is."""
    from matplotlib.ticker import MaxNLocator  # lazy: matplotlib, as in _plt

    plt = _plt()
    n = len(curves)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 3.6), squeeze=False, layout="constrained")
    legend = {}
    for ax, (name, c) in zip(axes[0], curves.items(), strict=True):
        twin = None
        for i, (key, values) in enumerate(c.items()):
            y = np.array([v if isinstance(v, (int, float)) else np.nan for v in values], float)
            if not np.isfinite(y).any():
                continue
            text, kind = CONVERGENCE_CURVES.get(key, (key.replace("_", " "), "other"))
            if kind != "ee" and twin is None:
                twin = ax.twinx()
                twin.set_ylabel("predicted gain (Mbit/J)" if kind == "gain" else "other")
            target = ax if kind == "ee" else twin
            scale = 1e-6 if kind in ("ee", "gain") else 1.0
            (line,) = target.plot(
                np.arange(1, len(y) + 1),
                y * scale,
                lw=1.4,
                marker="o",
                ms=3,
                color=f"C{i % 10}",
                ls="-" if kind == "ee" else "--",
                label=text,
            )
            legend.setdefault(text, line)
        ax.set_xlabel("iteration")
        ax.set_ylabel("EE (Mbit/J)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_title(_run_title(name), fontsize=9)
    fig.legend(
        legend.values(),
        legend.keys(),
        loc="outside lower center",
        ncol=min(n, 2, len(legend)),
        fontsize=7,
    )
    return save(fig, path, pdf)


def _run_title(run_name: str) -> str:
    """``sca/paper/s0`` -> "sca on paper, seed 0" (the name itself otherwise)."""
    parts = run_name.split("/")
    if len(parts) == 3 and parts[2][:1] == "s" and parts[2][1:].isdigit():
        return f"{parts[0]} on {parts[1]}, seed {parts[2][1:]}"
    return run_name


def rate_distribution(
    rates: dict[str, np.ndarray], r_min_bps: float, path: str | Path, pdf: bool = False
) -> list[Path]:
    """Empirical CDF of user rates at the final positions, with the R_min line."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, r in rates.items():
        x = np.sort(np.asarray(r)) / 1e6
        ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post", lw=1.2, label=name)
    ax.axvline(r_min_bps / 1e6, color="k", ls="--", lw=1, label="R_min")
    ax.set_xscale("log")
    from matplotlib.ticker import LogLocator, NullFormatter  # lazy: matplotlib, as in _plt

    ax.xaxis.set_major_locator(LogLocator(base=10.0, numticks=8))  # decades only
    ax.xaxis.set_minor_formatter(NullFormatter())  # no labels on minor ticks: no overlap
    ax.set_xlabel("user rate at the final slot (Mbit/s)")
    ax.set_ylabel("fraction of users")
    ax.legend(fontsize=7)
    return save(fig, path, pdf)


def ee_per_slot(series: dict[str, np.ndarray], path: str | Path, pdf: bool = False) -> list[Path]:
    """EE of every slot of the episode, one line per method (mean over seeds)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, ee in series.items():
        ax.plot(np.arange(1, len(ee) + 1), np.asarray(ee) / 1e6, lw=1.2, label=name)
    ax.set_xlabel("slot")
    ax.set_ylabel("EE (Mbit/J)")
    ax.legend(fontsize=7)
    return save(fig, path, pdf)


def sweep(
    points: dict[str, list[tuple[str, float]]], xlabel: str, path: str | Path, pdf: bool = False
) -> list[Path]:
    """EE against a swept setting (category on x), one line per method."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, pts in points.items():
        xs = [p[0] for p in pts]
        ax.plot(xs, [p[1] / 1e6 for p in pts], marker="o", lw=1.2, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("EE (Mbit/J)")
    ax.tick_params(axis="x", rotation=30)
    ax.legend(fontsize=7)
    return save(fig, path, pdf)


def power_sweep(sweeps: dict[str, dict], path: str | Path, pdf: bool = False) -> list[Path]:
    """EE and coverage of the loiter plan against its transmit power, P / P_max (the
    measured dEE/dP behind the OPSO-vs-GPSO finding); one line per problem."""
    plt = _plt()
    fig, (ax_ee, ax_cov) = plt.subplots(1, 2, figsize=(9, 3.4))
    for name, sw in sweeps.items():
        frac = np.asarray(sw["fractions"])
        ax_ee.plot(frac, np.asarray(sw["ee"]) / 1e6, marker="o", ms=3, label=name)
        ax_cov.plot(frac, 100 * np.asarray(sw["coverage"]), marker="o", ms=3, label=name)
    ax_ee.set_xlabel("transmit power / P_max")
    ax_ee.set_ylabel("EE (Mbit/J)")
    ax_ee.set_title("Loiter plan: EE against power")
    ax_cov.set_xlabel("transmit power / P_max")
    ax_cov.set_ylabel("coverage (%)")
    ax_cov.set_title("Loiter plan: coverage against power")
    ax_ee.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path, pdf)


PROFILE_STYLES = ("-", "--", "-.", ":")
"""Line styles of the performance profiles, cycled with the colours (tab10): lines that
coincide (methods at the same EE) stay apart by their dashes."""


def performance_profiles(
    profiles: dict[str, tuple],
    thresholds: np.ndarray,
    path: str | Path,
    pdf: bool = False,
    title: str | None = None,
) -> list[Path]:
    """Share of runs whose normalised EE exceeds each threshold, one step line per method
    with its 95 % stratified bootstrap band (Agarwal et al. 2021). The bands are light
    (alpha 0.07, no edge) and drawn first; the lines go on top, each method with its own
    colour and line style."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8.4, 4.0), layout="constrained")
    styles = {
        name: (f"C{i % 10}", PROFILE_STYLES[(i + i // 10) % len(PROFILE_STYLES)])
        for i, name in enumerate(profiles)
    }
    for name, (_, low, high) in profiles.items():
        ax.fill_between(
            thresholds,
            low,
            high,
            step="post",
            color=styles[name][0],
            alpha=0.07,
            lw=0,
            edgecolor="none",
            zorder=1,
        )
    for name, (frac, _, _) in profiles.items():
        colour, ls = styles[name]
        ax.step(thresholds, frac, where="post", lw=1.6, color=colour, ls=ls, zorder=3, label=name)
    if title:
        ax.set_title(title, fontsize=9)
    ax.set_xlabel("EE / reference (certified bound, else best known)")
    ax.set_ylabel("fraction of runs above")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.25, lw=0.5)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the curves
    return save(fig, path, pdf)


def robustness(
    curves: dict[str, dict[str, list[tuple]]],
    path: str | Path,
    pdf: bool = False,
    units: dict[str, str] | None = None,
    categorical: tuple[str, ...] = ("compute",),
    descending: tuple[str, ...] = ("compute",),
) -> list[Path]:
    """EE (top row) and unsafe slots (bottom row) against each disturbance's level, one
    line per method with its 95 % bootstrap band over seeds (closed-loop track); each
    method has its own colour and marker (up to 20 methods), and a hollow marker is a
    level where not every run is feasible. Level 0 is the undisturbed run. A disturbance
    in ``categorical`` puts its levels at equal steps, "calm" first (a processor's FLOP/s:
    the calm case, an infinitely fast one, has no place on a FLOP/s axis), from the
    largest level down for one in ``descending`` (so the disturbance grows to the right
    in every panel)."""
    plt = _plt()
    dists = sorted(curves)
    fig, axes = plt.subplots(
        2, len(dists), figsize=(3.2 * len(dists), 5.6), squeeze=False, sharey="row"
    )
    labels = sorted({label for per in curves.values() for label in per})
    colours = plt.get_cmap("tab20").colors
    style = {
        label: (colours[i % len(colours)], "osD^v<>ph*"[i % 10]) for i, label in enumerate(labels)
    }
    for col, dist in enumerate(dists):
        where, ticks = level_positions(curves[dist], dist in categorical, dist in descending)
        for label, pts in sorted(curves[dist].items()):
            _robustness_lines(axes[:, col], pts, where, style[label])
        unit = (units or {}).get(dist, "")
        for ax in axes[:, col]:
            if ticks:
                ax.set_xticks([x for x, _ in ticks], [t for _, t in ticks])
                ax.set_xlim(-0.5, len(ticks) - 0.5)
        axes[0, col].set_title(dist)
        note = ", decreasing" if ticks and dist in descending else ""
        axes[1, col].set_xlabel(f"level ({unit}{note})" if unit else "level")
    axes[0, 0].set_ylabel("EE (Mbit/J)")
    axes[1, 0].set_ylabel("unsafe slots (%)")
    handles = [
        plt.Line2D([], [], color=style[lab][0], marker=style[lab][1], lw=1.2, label=lab)
        for lab in labels
    ]
    handles.append(
        plt.Line2D(
            [], [], color="grey", marker="o", mfc="none", lw=0, label="not all runs feasible"
        )
    )
    ncol = min(7, len(handles))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=7)
    fig.tight_layout(rect=(0, 0.04 + 0.035 * math.ceil(len(handles) / ncol), 1, 1))
    return save(fig, path, pdf)


def level_positions(
    per_label: dict[str, list[tuple]], categorical: bool, descending: bool
) -> tuple[dict[float, float], list[tuple[int, str]] | None]:
    """Where each level of a disturbance goes on x, and the tick labels of a categorical
    axis (None for a numeric one): categorical levels at 0, 1, ... -- "calm" (level 0)
    first, then the others ascending, or descending when ``descending``."""
    levels = sorted({float(p[0]) for pts in per_label.values() for p in pts})
    if not categorical:
        return {lv: lv for lv in levels}, None
    order = [lv for lv in levels if lv == 0.0]
    order += sorted((lv for lv in levels if lv != 0.0), reverse=descending)
    ticks = [(i, "calm" if lv == 0.0 else f"{lv:.3g}") for i, lv in enumerate(order)]
    return {lv: float(i) for i, lv in enumerate(order)}, ticks


def _robustness_lines(axes, pts, where: dict[float, float], style) -> None:
    """One method's EE (``axes[0]``) and unsafe-slot (``axes[1]``) line, markers (hollow
    where not every run is feasible) and band, at the x of ``where``."""
    colour, marker = style
    pts = sorted(pts, key=lambda p: where[float(p[0])])
    x = np.array([where[float(p[0])] for p in pts])
    feasible = np.array([bool(p[7]) if len(p) > 7 else True for p in pts])
    for ax, (mid, lo, hi), scale in zip(axes, ((1, 2, 3), (4, 5, 6)), (1e6, 1.0), strict=True):
        y = np.array([p[mid] for p in pts]) / scale
        ax.plot(x, y, color=colour, lw=1.2)
        for filled in (True, False):
            sel = feasible == filled
            ax.scatter(
                x[sel],
                y[sel],
                marker=marker,
                s=22,
                edgecolors=colour,
                facecolors=colour if filled else "none",
                zorder=3,
            )
        low = np.array([p[lo] for p in pts]) / scale
        high = np.array([p[hi] for p in pts]) / scale
        if np.isfinite(low).all():
            ax.fill_between(x, low, high, color=colour, alpha=0.12, lw=0)
