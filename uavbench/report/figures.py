"""Figures (matplotlib, imported lazily so that ``import uavbench`` stays light)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_threats(ax, scenario) -> None:
    """Threat discs (filled) and their safety margin r + d_safe (dashed)."""
    from matplotlib.patches import Circle

    for i, t in enumerate(scenario.threats):
        ax.add_patch(Circle(t.center, t.radius_m, color="tab:red", alpha=0.18,
                            label="threat zone" if i == 0 else None))
        ax.add_patch(Circle(t.center, t.radius_m + scenario.params.d_safe_m, fill=False,
                            ls="--", lw=0.8, color="tab:red",
                            label="r + d_safe" if i == 0 else None))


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
    fig.savefig(path, dpi=150, bbox_inches="tight")
    written = [path]
    if pdf:
        fig.savefig(path.with_suffix(".pdf"), bbox_inches="tight")
        written.append(path.with_suffix(".pdf"))
    plt.close(fig)
    return written


def deployment_map(scenario, takm, ckm, path: str | Path, pdf: bool = False) -> list[Path]:
    """Users, threat zones with margin, and CKM vs TAKM centroids."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    draw_threats(ax, scenario)
    ax.scatter(scenario.users[:, 0], scenario.users[:, 1], s=5, c=takm.assignment,
               cmap="tab10", alpha=0.7, label="users (TAKM cluster)")
    ax.scatter(*ckm.centroids.T, marker="x", s=90, c="k", label="CKM centroid")
    ax.scatter(*takm.centroids.T, marker="*", s=160, c="tab:green", edgecolors="k",
               label="TAKM centroid")
    for i, c in enumerate(takm.centroids):
        ax.annotate(f"UAV {i}", c, textcoords="offset points", xytext=(6, 6), fontsize=8)
    _frame(ax, scenario, f"{scenario.name}: K = {scenario.n_users}, M = {takm.n_uavs}")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
    return save(fig, path, pdf)


def trajectories(scenario, plans: dict, path: str | Path, pdf: bool = False) -> list[Path]:
    """One panel per method: every UAV's path over the episode, start marked."""
    plt = _plt()
    n = max(1, len(plans))
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    for ax, (name, plan) in zip(axes.ravel(), plans.items(), strict=False):
        draw_threats(ax, scenario)
        ax.scatter(scenario.users[:, 0], scenario.users[:, 1], s=2, c="0.6")
        for m in range(plan.n_uavs):
            xy = plan.positions[:, m]
            ax.plot(xy[:, 0], xy[:, 1], lw=1.2)
            ax.scatter(*xy[0], marker="o", s=15, c="k")
        _frame(ax, scenario, name)
    for ax in axes.ravel()[len(plans):]:
        ax.axis("off")
    return save(fig, path, pdf)
