"""The plots an NVH engineer reads: responses against pinion speed along the paths a run-up
and a run-down take (the quasi-static sweeps of hypoid_jax.response._hysteresis), and the
DTE order spectrum against speed as a colour map, the way run-up measurements are shown."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.lines import Line2D

from ._plotting import (
    _BRANCH_COLOUR,
    _DOWN_COLOUR,
    _PRIORITY,
    _UP_COLOUR,
    LABELS,
    _draw_branch,
    pyplot,
    title_of,
)

SWEEPS = {"up": ("path_up", _UP_COLOUR, "run-up"), "down": ("path_down", _DOWN_COLOUR, "run-down")}
_PATH_LINE = {"linewidth": 4.0, "alpha": 0.55, "solid_capstyle": "butt"}
GRID = 600  # speeds sampled along a sweep for the order map


def _rpm_of(response):
    if response.gear is None or response.parameter != "w":
        raise ValueError("NVH plots need a physical gear set and a curve over ω̄")
    per_w = float(response.gear.pinion_rpm(1.0))
    return lambda w: np.asarray(w) * per_w


def sweep_legs(response, sweep: str, column: str):
    """The legs of a run-up ("up") or run-down ("down"), in the order swept: a list of
    (ω̄ array, column values) along a stable run of the branch, or None off the branch
    (where the sweep is on another orbit: period 2, chaos, ...)."""
    if sweep not in SWEEPS:
        raise ValueError(f"sweep must be 'up' or 'down', got {sweep!r}")
    df = response.to_dataframe()
    w, values = df[response.parameter].to_numpy(), df[column].to_numpy(dtype=float)
    sp = response._special_columns()
    sp_w = np.asarray(sp[response.parameter], dtype=float)
    sp_v = np.asarray(sp[column], dtype=float) if column in sp else np.full(sp_w.shape, np.nan)
    sp_bracket = np.asarray(sp["branch_index"], dtype=int)
    sp_kind = list(sp["type"])

    def at(end, first, last):
        """The value at ω̄ = end on the stable run first..last: inside it interpolated;
        beyond its end point (the segment ends at the special point of the bracket there,
        as the sweep rule places it) interpolated towards that point."""
        ws, vs = w[first : last + 1], values[first : last + 1]
        order = np.argsort(ws)
        if ws[order[0]] <= end <= ws[order[-1]]:
            return float(np.interp(end, ws[order], vs[order]))
        k = first + int(order[0] if end < ws[order[0]] else order[-1])  # the run's end point
        bracket = k if k == first else k + 1  # the bracket beyond it
        hits = [m for m in np.nonzero(sp_bracket == bracket)[0] if np.isfinite(sp_v[m])]
        if not hits:
            return float(values[k])
        # the special point a stable segment ends at, by the sweep rule's priority
        m = min(hits, key=lambda m: _PRIORITY.index(sp_kind[m]) if sp_kind[m] in _PRIORITY
                else len(_PRIORITY))  # fmt: skip
        if sp_w[m] == w[k]:
            return float(sp_v[m])
        t = (end - w[k]) / (sp_w[m] - w[k])
        return float(values[k] + t * (sp_v[m] - values[k]))

    legs = []
    for first, last, lo, hi in getattr(response.hysteresis(), SWEEPS[sweep][0]):
        if first is None:
            legs.append(None)
            continue
        ws, vs = w[first : last + 1], values[first : last + 1]
        order = np.argsort(ws)
        ws, vs = ws[order], vs[order]
        inside = (ws > lo) & (ws < hi)
        ends = at(lo, first, last), at(hi, first, last)
        legs.append((np.r_[lo, ws[inside], hi], np.r_[ends[0], vs[inside], ends[1]]))
    return legs


def draw_sweeps(ax, response, y: str, sweeps=("up", "down")) -> list:
    """The run-up and run-down paths over a curve drawn against rpm: thick lines along the
    orbits they follow, thin verticals at their jumps; legend handles."""
    to_rpm = _rpm_of(response)
    handles = []
    for sweep in sweeps:
        _, colour, name = SWEEPS[sweep]
        previous = None
        for leg in sweep_legs(response, sweep, y):
            if leg is None:
                previous = None
                continue
            ws, vs = leg
            ax.plot(to_rpm(ws), vs, color=colour, zorder=3, **_PATH_LINE)
            start = 0 if sweep == "up" else -1
            if previous is not None:  # the jump onto this leg
                ax.plot(to_rpm([ws[start]] * 2), [previous, vs[start]], color=colour, lw=1.2,
                        zorder=3)  # fmt: skip
            previous = vs[-1 if sweep == "up" else 0]
        handles.append(Line2D([], [], color=colour, label=name, **_PATH_LINE))
    return handles


def plot_nvh(response, fig=None, title: str | None = None):
    """DTE peak-to-peak, dynamic factor and peak mesh force against pinion speed: the whole
    curve faint (solid stable, dashed unstable), the run-up and run-down paths over it.

    Returns:
        The Figure.
    """
    to_rpm = _rpm_of(response)
    if fig is None:
        fig = pyplot().figure(figsize=(9, 9), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    df = response.to_dataframe()
    for ax, y in zip(axes, ("dte_pp_um", "dynamic_factor", "max_mesh_force_N"), strict=True):
        no_special = {"type": [], "branch_index": []}  # stability cuts at midpoints
        branch = _draw_branch(ax, df, no_special, "rpm", y, _BRANCH_COLOUR, alpha=0.35)
        paths = draw_sweeps(ax, response, y)
        ax.set_ylabel(LABELS[y])
        ax.grid(True, alpha=0.3)
    axes[0].legend(handles=paths + branch, loc="upper right", fontsize=8, framealpha=0.9)
    lo, hi = (float(to_rpm(b)) for b in response.bounds)
    axes[-1].set_xlim(lo, hi)
    axes[-1].set_xlabel("pinion speed (rpm)")
    fig.suptitle(title if title is not None else title_of(response), fontsize=10)
    return fig


def order_map(response, sweep: str = "up", n: int = GRID):
    """(rpm grid, harmonic numbers k = 1..K, DTE harmonic amplitudes (µm), K×n) along a
    run-up or run-down; NaN where the sweep is off the branch."""
    to_rpm = _rpm_of(response)
    df = response.to_dataframe()
    ks = sorted(int(c[1:]) for c in df.columns if c[0] == "h" and c[1:].isdigit())
    ks = [k for k in ks if k > 0]
    lo, hi = response.bounds
    grid = np.linspace(lo, hi, n)
    um = float(response.gear.half_backlash) * 1e6
    values = np.full((len(ks), n), np.nan)
    for row, k in enumerate(ks):
        for leg in sweep_legs(response, sweep, f"h{k}"):
            if leg is None:
                continue
            ws, vs = leg
            inside = (grid >= ws[0]) & (grid <= ws[-1])
            values[row, inside] = np.interp(grid[inside], ws, vs) * um
    return to_rpm(grid), np.array(ks), values


def plot_order_map(response, ax=None, sweep: str = "up", title: str | None = None):
    """The DTE order spectrum against pinion speed along a run-up (or run-down): colour is
    the amplitude (µm, log scale) of harmonic k of the orbit, k/N of the mesh frequency
    (mesh order k/N, pinion order k·Z_p/N); blank where the sweep is off the branch.

    Returns:
        The Axes.
    """
    rpm, ks, values = order_map(response, sweep)
    if ax is None:
        _, ax = pyplot().subplots(figsize=(9, 4.5), layout="constrained")
    finite = values[np.isfinite(values) & (values > 0)]
    top = float(finite.max()) if finite.size else 1.0
    norm = LogNorm(vmin=max(top * 1e-4, 1e-6), vmax=top)
    clipped = np.where(values > 0, values, np.nan)
    n = response.branch.n_periods
    mesh = ax.pcolormesh(rpm, ks / n, clipped, norm=norm, cmap="viridis", shading="nearest")
    ax.figure.colorbar(mesh, ax=ax, label="DTE harmonic amplitude (µm)")
    teeth = float(response.gear.pinion_teeth)
    ax.set_yticks(ks / n, [f"{k / n:g} (pinion {k * teeth / n:g})" for k in ks])
    if np.isnan(values).all(axis=0).any():
        ax.text(0.01, 1.01, f"blank: the {SWEEPS[sweep][2]} is on another orbit (period 2, chaos)",
                transform=ax.transAxes, fontsize=8, va="bottom")  # fmt: skip
    ax.set_ylabel("mesh order (pinion order)")
    ax.set_xlabel("pinion speed (rpm)")
    name = SWEEPS[sweep][2]
    ax.set_title(title if title is not None else f"{name}: {title_of(response)}", fontsize=10)
    return ax
