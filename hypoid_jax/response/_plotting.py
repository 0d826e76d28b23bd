"""Matplotlib figures of frequency responses.

Without a display (no DISPLAY / WAYLAND_DISPLAY, not inside IPython, no MPLBACKEND chosen)
the Agg backend is selected before pyplot is first imported, so scripts and the CLI work on
headless machines. `FrequencyResponse.save` draws on a bare `Figure` and needs no backend.
"""

from __future__ import annotations

import os
import sys

from matplotlib.lines import Line2D
from matplotlib.patches import Patch

STYLE = {  # type: (marker, colour, label)
    "fold": ("s", "tab:red", "fold"),
    "period_doubling": ("D", "tab:purple", "period doubling"),
    "neimark_sacker": ("h", "tab:olive", "Neimark–Sacker"),
    "branch_point": ("*", "tab:brown", "branch point"),
    "contact_loss": ("v", "tab:pink", "grazing: contact loss"),
    "back_flank": ("^", "tab:cyan", "grazing: back-flank impact"),
    "peak": ("o", "gold", "resonance peak"),
}
_PRIORITY = ("fold", "period_doubling", "neimark_sacker", "branch_point", "grazing")
_BRANCH_COLOUR = "tab:blue"
_UP_COLOUR, _DOWN_COLOUR = "tab:orange", "tab:green"
STABLE_LINE = {"linestyle": "-", "linewidth": 1.8}
UNSTABLE_LINE = {"linestyle": (0, (4, 2.5)), "linewidth": 1.2}

LABELS = {
    "amplitude": "DTE amplitude (x_max − x_min)/2  [X = δ/b]",
    "x_max": "max X = δ/b",
    "x_min": "min X = δ/b",
    "mean": "mean X = δ/b",
    "rms": "RMS of X about its mean",
    "dte_pp_um": "DTE peak-to-peak (µm)",
    "max_mesh_force_N": "max mesh force (N)",
    "dynamic_factor": "dynamic factor F_max / F_m",
    "max_dte_acceleration_m_s2": "max DTE acceleration (m/s²)",
}


def _headless() -> bool:
    if os.environ.get("MPLBACKEND") or "IPython" in sys.modules:
        return False
    if sys.platform in ("darwin", "win32"):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def pyplot():
    import matplotlib

    if _headless() and "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _y_scale(response, y: str) -> float | None:
    """Factor from amplitude to column y, where y is proportional to it (else None)."""
    if y == "amplitude":
        return 1.0
    if y == "dte_pp_um" and response.gear is not None:
        return 2.0 * float(response.gear.half_backlash) * 1e6
    return None


def curve_pieces(x, yv, stable, special_at):
    """Polylines of constant stability; a change between points i−1 and i is split at the
    special point of that bracket (special_at(i) -> (x, y) or None), else at the midpoint."""
    pieces = []  # (stable, xs, ys)
    xs, ys = [x[0]], [yv[0]]
    for i in range(1, len(x)):
        if stable[i] == stable[i - 1]:
            xs.append(x[i])
            ys.append(yv[i])
            continue
        cut = special_at(i) or (0.5 * (x[i - 1] + x[i]), 0.5 * (yv[i - 1] + yv[i]))
        xs.append(cut[0])
        ys.append(cut[1])
        pieces.append((bool(stable[i - 1]), xs, ys))
        xs, ys = [cut[0], x[i]], [cut[1], yv[i]]
    pieces.append((bool(stable[-1]), xs, ys))
    return pieces


def _draw_branch(ax, df, sp, p: str, y: str) -> list:
    """The branch, solid where stable and dashed where not; legend handles."""
    x, yv, stable = df[p].to_numpy(), df[y].to_numpy(), df["stable"].to_numpy()
    if not len(x):
        return []
    kinds, index = sp["type"], sp["branch_index"]

    def special_at(i):  # where stability changes inside bracket [i - 1, i]
        if y not in sp:
            return None
        hits = [j for j in range(len(kinds)) if index[j] == i and kinds[j] in _PRIORITY]
        if not hits:
            return None
        j = min(hits, key=lambda j: _PRIORITY.index(kinds[j]))
        return float(sp[p][j]), float(sp[y][j])

    for is_stable, xs, ys in curve_pieces(x, yv, stable, special_at):
        style = STABLE_LINE if is_stable else UNSTABLE_LINE
        ax.plot(xs, ys, color=_BRANCH_COLOUR, zorder=2, **style)
    return [
        Line2D([], [], color=_BRANCH_COLOUR, label="stable", **STABLE_LINE),
        Line2D([], [], color=_BRANCH_COLOUR, label="unstable", **UNSTABLE_LINE),
    ]


def _draw_special(ax, sp, p: str, y: str) -> list:
    """Special points, one marker style per type (open: not converged); legend handles."""
    if y not in sp:  # a per-point diagnostic (det_error, newton_steps): no special points
        return []
    order = list(STYLE)
    keys = [surface or kind for kind, surface in zip(sp["type"], sp["surface"], strict=True)]
    handles, shown = [], set()
    for j in sorted(
        range(len(keys)), key=lambda j: order.index(keys[j]) if keys[j] in order else len(order)
    ):
        marker, colour, label = STYLE.get(keys[j], ("o", "tab:gray", keys[j]))
        ok = bool(sp["converged"][j])
        look = {
            "linestyle": "none",
            "marker": marker,
            "markersize": 10 if marker == "*" else 7,
            "markerfacecolor": colour if ok else "none",
            "markeredgecolor": "black" if ok else colour,
            "markeredgewidth": 0.7 if ok else 1.4,
        }
        ax.plot(sp[p][j], sp[y][j], zorder=4, **look)
        if (keys[j], ok) not in shown:
            shown.add((keys[j], ok))
            name = label + ("" if ok else " (not converged)")
            handles.append(Line2D([], [], label=name, **look))
    return handles


def _draw_jumps(ax, h, scale: float, name: str) -> list:
    """Vertical arrows at the sweep jumps that land on the branch; legend handles."""
    handles = []
    for jumps, colour, label in (
        (h.jump_up, _UP_COLOUR, f"jump, up-sweep ({name} increasing)"),
        (h.jump_down, _DOWN_COLOUR, f"jump, down-sweep ({name} decreasing)"),
    ):
        landing = [j for j in jumps if j.amplitude_to is not None]
        for jump in landing:
            ax.annotate(
                "",
                xy=(jump.w, jump.amplitude_to * scale),
                xytext=(jump.w, jump.amplitude_from * scale),
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": colour,
                    "lw": 1.4,
                    "shrinkA": 0,
                    "shrinkB": 0,
                    "mutation_scale": 14,
                },
                zorder=5,  # above the markers, so a head landing on one stays visible
            )
        if landing:
            handles.append(Line2D([], [], color=colour, linewidth=1.6, label=label))
    return handles


def _draw_off_branch(ax, h, n_periods: int) -> list:
    """Grey where neither sweep has a stable orbit of the branch; a bar along the bottom in
    the sweep's colour wherever one sweep is off the branch (e.g. on a period-2 orbit)."""
    handles = []
    gaps = _overlap(h.off_branch_up, h.off_branch_down)
    for a, b in gaps:
        ax.axvspan(a, b, color="0.5", alpha=0.12, linewidth=0, zorder=0)
    if gaps:
        label = f"no stable period-{n_periods} orbit on the branch"
        handles.append(Patch(color="0.5", alpha=0.25, label=label))
    for intervals, colour, (y0, y1), name in (
        (h.off_branch_up, _UP_COLOUR, (0.0, 0.015), "up"),
        (h.off_branch_down, _DOWN_COLOUR, (0.015, 0.03), "down"),
    ):
        for a, b in intervals:
            ax.axvspan(a, b, ymin=y0, ymax=y1, color=colour, alpha=0.8, linewidth=0)
        if intervals:
            label = f"{name}-sweep off the branch (period-{2 * n_periods}, ...)"
            handles.append(Patch(color=colour, alpha=0.8, label=label))
    return handles


def _overlap(a, b):
    """Intersections of two lists of intervals."""
    out = []
    for x0, x1 in a:
        for y0, y1 in b:
            lo, hi = max(x0, y0), min(x1, y1)
            if hi > lo:
                out.append((lo, hi))
    return out


def plot_frc(response, ax=None, y: str = "amplitude"):
    """Draw a frequency-response curve: y against ω̄ (or the continued parameter).

    Stable orbits solid, unstable dashed; special points marked by type (open markers:
    refinement not converged); the jumps of quasi-static up- and down-sweeps as arrows
    (for y = amplitude or dte_pp_um); a top axis in pinion rpm and, for the amplitude, a
    right axis in µm when a gear set is known.

    Args:
        response: a FrequencyResponse.
        ax: Axes to draw on (default: a new figure via pyplot).
        y: a column of `response.to_dataframe()` ("amplitude", "dte_pp_um", "x_max",
            "max_mesh_force_N", "dynamic_factor", ...).

    Returns:
        The Axes.
    """
    df = response.to_dataframe()
    if y not in df.columns or y in ("stable", "regime"):
        raise ValueError(f"y must be a numeric column of to_dataframe(), got {y!r}")
    if ax is None:
        _, ax = pyplot().subplots(figsize=(9, 5.5), layout="constrained")
    p = response.parameter
    sp = response._special_columns()
    handles = _draw_branch(ax, df, sp, p, y)
    handles += _draw_special(ax, sp, p, y)
    h = response.hysteresis()
    scale = _y_scale(response, y)
    if scale is not None:
        handles += _draw_jumps(ax, h, scale, "ω̄" if p == "w" else p)
    handles += _draw_off_branch(ax, h, response.branch.n_periods)

    lo, hi = response.bounds
    pad = 0.01 * (hi - lo)
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_xlabel("frequency ratio ω̄ = ω_m / ω_n" if p == "w" else p)
    ax.set_ylabel(LABELS.get(y, y))
    ax.grid(True, alpha=0.3)
    gear = response.gear
    if gear is not None and p == "w":
        per_w = float(gear.pinion_rpm(1.0))
        top = ax.secondary_xaxis("top", functions=(lambda w: w * per_w, lambda r: r / per_w))
        top.set_xlabel("pinion speed (rpm)")
        if y == "amplitude":
            um = float(gear.half_backlash) * 1e6
            right = ax.secondary_yaxis("right", functions=(lambda a: a * um, lambda d: d / um))
            right.set_ylabel("DTE amplitude (µm)")
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
    return ax
