"""Figures (matplotlib lives only here): draws data it is given, computes nothing else."""

from __future__ import annotations

import numpy as np

from .scenario import write_atomic

__all__ = ["draw_environment", "draw_plan", "plan_figure", "risk_figure", "ellipse_points", "save_figure"]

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

    from .geometry import convex_hull_2d

    for ob in environment.obstacles:
        # in 3D, the obstacle's shadow on the (x, y) plane
        outline = ob.vertices if ob.dim == 2 else convex_hull_2d(ob.vertices[:, :2])
        ax.add_patch(Polygon(outline, closed=True, **OBSTACLE_STYLE))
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


def _plan_panel(ax, environment, mean, covs, title, radius, legend):
    draw_environment(ax, environment)
    draw_plan(ax, mean, covs, radius=radius, label=legend)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if legend:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        # below the axes, where it covers neither the plan nor an obstacle
        ax.legend(
            handles=[Line2D([], [], color="#1f77b4", marker=".", label=legend), Patch(**OBSTACLE_STYLE, label="obstacles")],
            loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8, frameon=False,
        )


def plan_figure(environment, mean, covs, title: str, radius: float = 2.0, legend: str | None = None):
    """One panel: obstacles, plan and ellipses (the (x, y) projection in 3D); returns the figure."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 6.0))
    _plan_panel(ax, environment, mean, covs, title, radius, legend)
    fig.tight_layout()
    return fig


def risk_figure(environment, mean, covs, title: str, bounds, estimates, radius: float = 2.0):
    """The plan with its ellipses beside its bounds and estimates.

    Parameters
    ----------
    environment : Environment
    mean : ndarray, shape (T+1, d)
    covs : ndarray, shape (T+1, d, d)
    title : str
    bounds : list of (name, kind, value)
    estimates : list of (name, value, low, high)
        Point estimates and their 95% intervals.
    """
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 5.6), gridspec_kw={"width_ratios": [1.0, 1.1]})
    _plan_panel(ax, environment, mean, covs, title, radius, f"planned positions, {radius:g}-sigma ellipses")
    rows = [(n, k, v, None, None) for n, k, v in bounds] + [(n, "estimate", v, lo, hi) for n, v, lo, hi in estimates]
    colors = {"upper": "#d62728", "lower": "#2ca02c", "estimate": "black"}
    y = np.arange(len(rows))[::-1]
    for yi, (name, kind, v, lo, hi) in zip(y, rows):
        if lo is not None:
            bx.plot([lo, hi], [yi, yi], color="black", linewidth=2.5, alpha=0.4)
        bx.plot([v], [yi], "o" if kind == "estimate" else ("v" if kind == "lower" else "^"), color=colors[kind])
    for est in (r for r in rows if r[1] == "estimate"):
        bx.axvline(est[2], color="black", linewidth=0.6, linestyle=":")
    bx.set_yticks(y)
    bx.set_yticklabels([f"{r[0]} ({r[1]})" for r in rows], fontsize=8)
    bx.set_xlabel("probability of collision")
    bx.set_title("bounds and estimates", fontsize=10)
    bx.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def save_figure(fig, path) -> None:
    """Write a figure (PNG by the suffix of ``path``) atomically, and close it."""
    from pathlib import Path

    fmt = Path(path).suffix.lstrip(".") or "png"
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=130, format=fmt))
    _plt().close(fig)


def plan_panels(environment, panels, suptitle: str, ncols: int = 2):
    """Several plans in one figure, one panel each.

    Parameters
    ----------
    panels : list of dict
        Each with ``mean`` (T+1, 2), ``covs`` (T+1, 2, 2) or None (no
        ellipses), ``radius`` (Mahalanobis radius of its ellipses) and ``title``.
    """
    plt = _plt()
    nrows = int(np.ceil(len(panels) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 4.6 * nrows), squeeze=False)
    for ax, panel in zip(axes.flat, panels):
        draw_environment(ax, environment)
        draw_plan(ax, panel["mean"], panel["covs"], radius=panel["radius"])
        ax.set_title(panel["title"], fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig.legend(
        handles=[
            Line2D([], [], color="#1f77b4", marker=".", label="planned positions and confidence ellipses"
                   if any(p.get("covs") is not None for p in panels) else "planned positions"),
            Patch(**OBSTACLE_STYLE, label="obstacles"),
        ],
        loc="lower center",
        ncol=2,
        fontsize=9,
    )
    fig.suptitle(suptitle)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return fig


_STYLES = {
    "upper": dict(linestyle="-", marker="^"),
    "lower": dict(linestyle="--", marker="v"),
    "estimate": dict(linestyle="-", marker="o", color="black", linewidth=2.2),
}


def lines_figure(x, series, title: str, xlabel: str, ylabel: str, log: bool = False, xticks=None, log_panel: bool = False):
    """Curves against a common x.

    Parameters
    ----------
    x : array_like, shape (k,)
    series : list of dict
        Each with ``label``, ``y`` (k,), ``kind`` ('upper', 'lower' or
        'estimate', which sets the style) and optionally ``low``/``high``
        (k,) for an interval drawn as a band, and ``style`` overrides.
    log : bool
        Logarithmic y axis.
    log_panel : bool
        Add a second panel with the same curves on a logarithmic y axis (for
        values spanning several decades).
    """
    plt = _plt()
    ncols = 2 if log_panel else 1
    fig, axes = plt.subplots(1, ncols, figsize=(7.0 * ncols, 4.8), squeeze=False)
    for k, ax in enumerate(axes.flat):
        logy = log or k == 1
        for s in series:
            style = dict(_STYLES.get(s.get("kind", "upper"), {}))
            style.update(s.get("style", {}))
            y = np.asarray(s["y"], dtype=float)
            if logy:
                y = np.where(y > 0, y, np.nan)  # zeros cannot be drawn on a log axis
            ax.plot(x, y, label=s["label"], markersize=4, **style)
            if "low" in s and "high" in s:
                ax.fill_between(x, s["low"], s["high"], color=style.get("color", "grey"), alpha=0.2, linewidth=0)
        if logy:
            ax.set_yscale("log")
        if xticks is not None:
            ax.set_xticks(xticks)
        ax.set_title(title + (" (log scale)" if log_panel and k == 1 else ""))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3, which="both" if logy else "major")
    axes.flat[0].legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def write_csv(path, header, rows) -> None:
    """Write rows of plain values as CSV, atomically."""
    import csv

    def write(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)

    write_atomic(path, write)


def write_text(path, text: str) -> None:
    """Write a text file, atomically."""

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    write_atomic(path, write)


def step_colors(n: int) -> list:
    """n colors from light to dark (coarse to fine discretization)."""
    plt = _plt()
    cmap = plt.get_cmap("viridis")
    return [cmap(0.85 - 0.75 * i / max(n - 1, 1)) for i in range(n)]
