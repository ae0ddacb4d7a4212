"""Figures (matplotlib lives only here): draws data it is given, computes nothing else."""

from __future__ import annotations

import numpy as np

__all__ = ["draw_environment", "draw_plan", "plan_figure", "ellipse_points", "save_figure"]

OBSTACLE_STYLE = dict(facecolor="#d62728", edgecolor="#7f0000", alpha=0.75, linewidth=1.0)


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in {"agg", "pdf", "svg", "ps", "cairo"}:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def ellipse_points(center, cov, radius: float, n: int = 64) -> np.ndarray:
    """Boundary of {x : (x - c)^T cov^-1 (x - c) <= radius^2}, shape (n, 2).

    A singular cov gives the degenerate (flat or point) ellipse.
    """
    lam, U = np.linalg.eigh(np.asarray(cov, dtype=float))
    a = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    return np.asarray(center) + (U @ (np.sqrt(np.clip(lam, 0, None))[:, None] * circle)).T * radius


def draw_environment(ax, environment, workspace: bool = True) -> None:
    """Obstacles as filled polygons (2D), the workspace as the axes limits."""
    from matplotlib.patches import Polygon

    for ob in environment.obstacles:
        ax.add_patch(Polygon(ob.vertices[:, :2], closed=True, **OBSTACLE_STYLE))
    if workspace:
        lo, hi = environment.workspace.vertices.min(0), environment.workspace.vertices.max(0)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")


def draw_plan(ax, mean, covs=None, radius: float = 2.0, color="#1f77b4", label=None, ellipse_alpha=0.35) -> None:
    """The planned positions and, if given, one confidence ellipse per step.

    Parameters
    ----------
    mean : ndarray, shape (T+1, 2)
    covs : ndarray, shape (T+1, 2, 2), optional
    radius : float
        Mahalanobis radius of the ellipses (2 for 2-sigma; sqrt(chi2_2^-1(alpha))
        for a confidence level alpha).
    """
    mean = np.asarray(mean)
    if covs is not None:
        for c, S in zip(mean, covs):
            e = ellipse_points(c[:2], np.asarray(S)[:2, :2], radius)
            ax.plot(e[:, 0], e[:, 1], color=color, alpha=ellipse_alpha, linewidth=0.8)
    ax.plot(mean[:, 0], mean[:, 1], ".-", color=color, markersize=3, linewidth=1.2, label=label)
    ax.plot(*mean[0, :2], "o", color="black", markersize=5)
    ax.plot(*mean[-1, :2], "*", color="black", markersize=9)


def plan_figure(environment, mean, covs, title: str, radius: float = 2.0, legend: str | None = None):
    """One panel: obstacles, plan and ellipses; returns the figure."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    draw_environment(ax, environment)
    draw_plan(ax, mean, covs, radius=radius, label=legend)
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if legend:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        ax.legend(
            handles=[
                Line2D([], [], color="#1f77b4", marker=".", label=legend),
                Patch(**OBSTACLE_STYLE, label="obstacles"),
            ],
            loc="lower right",
            fontsize=8,
        )
    fig.tight_layout()
    return fig


def save_figure(fig, path) -> None:
    """Write a figure (PNG by the suffix) and close it."""
    fig.savefig(path, dpi=130)
    _plt().close(fig)
