"""Matplotlib figures of frequency responses.

Without a display (no DISPLAY / WAYLAND_DISPLAY, not inside IPython, no MPLBACKEND chosen)
the Agg backend is selected before pyplot is first imported, so scripts and the CLI work on
headless machines. `FrequencyResponse.save` draws on a bare `Figure` and needs no backend.
"""

from __future__ import annotations

import math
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


def _draw_branch(ax, df, sp, p: str, y: str, colour: str = _BRANCH_COLOUR, alpha=1.0) -> list:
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
        ax.plot(xs, ys, color=colour, alpha=alpha, zorder=2, **style)
    return [
        Line2D([], [], color=colour, label="stable", **STABLE_LINE),
        Line2D([], [], color=colour, label="unstable", **UNSTABLE_LINE),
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


def _draw_jumps(ax, h, scale: float, name: str, to_x=lambda w: w) -> list:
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
                xy=(to_x(jump.w), jump.amplitude_to * scale),
                xytext=(to_x(jump.w), jump.amplitude_from * scale),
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


def _draw_off_branch(ax, h, n_periods: int, to_x=lambda w: w) -> list:
    """Grey where neither sweep has a stable orbit of the branch; a bar along the bottom in
    the sweep's colour wherever one sweep is off the branch (e.g. on a period-2 orbit)."""
    handles = []
    gaps = _overlap(h.off_branch_up, h.off_branch_down)
    for a, b in gaps:
        ax.axvspan(to_x(a), to_x(b), color="0.5", alpha=0.12, linewidth=0, zorder=0)
    if gaps:
        label = f"no stable period-{n_periods} orbit on the branch"
        handles.append(Patch(color="0.5", alpha=0.25, label=label))
    for intervals, colour, (y0, y1), name in (
        (h.off_branch_up, _UP_COLOUR, (0.0, 0.015), "up"),
        (h.off_branch_down, _DOWN_COLOUR, (0.015, 0.03), "down"),
    ):
        for a, b in intervals:
            ax.axvspan(to_x(a), to_x(b), ymin=y0, ymax=y1, color=colour, alpha=0.8, linewidth=0)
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


def title_of(response, name: str | None = None) -> str:
    """A title naming the set and its load: `name` (e.g. the config file), then F_m, b, ζ."""
    gear = response.gear
    if gear is None:
        m = response.branch.model
        what = f"F̄m = {float(m.Fm):.4g}, ζ = {float(m.zeta):.4g} (non-dimensional)"
    else:
        f_n = float(gear.natural_frequency) / (2 * math.pi)
        what = (
            f"F_m = {float(gear.mean_force):.5g} N, b = {float(gear.half_backlash) * 1e6:.4g} µm,"
            f" ζ = {float(gear.zeta):.3g}, f_n = {f_n:.4g} Hz"
        )
    return f"{name}: {what}" if name else what


def x_column(response, x: str) -> str:
    """The dataframe column of the x axis: the continued parameter, or "rpm"."""
    if x not in ("w", "rpm"):
        raise ValueError(f"x must be 'w' or 'rpm', got {x!r}")
    if x == "rpm":
        if response.gear is None or response.parameter != "w":
            raise ValueError("x='rpm' needs a physical gear set and a curve over ω̄")
        return "rpm"
    return response.parameter


def plot_frc(
    response,
    ax=None,
    y: str = "amplitude",
    *,
    x: str = "w",
    label: str | None = None,
    color: str | None = None,
    labels=None,
    colors=None,
    title: str | None = None,
):
    """Draw a frequency-response curve, or several designs on one axes.

    Stable orbits solid, unstable dashed; special points marked by type (open markers:
    refinement not converged). For one curve also the jumps of quasi-static up- and
    down-sweeps as arrows (for y = amplitude or dte_pp_um), the ω̄ ranges with no stable
    orbit of the branch, a top axis in pinion rpm (or ω̄ when x = "rpm") and, for the
    amplitude, a right axis in µm when a gear set is known.

    Args:
        response: a FrequencyResponse, or a list of them (one colour and legend entry each).
        ax: Axes to draw on (default: a new figure via pyplot).
        y: a column of `response.to_dataframe()` ("amplitude", "dte_pp_um", "x_max",
            "max_mesh_force_N", "dynamic_factor", ...).
        x: "w" (the frequency ratio, or the continued parameter) or "rpm" (pinion speed).
        label, color: legend label and colour of a single curve.
        labels, colors: the same per curve of a list (default "design 1", ... and the
            matplotlib cycle).
        title: the axes title (default: the load and backlash of a single curve; none for
            several unless given).

    Returns:
        The Axes.
    """
    many = isinstance(response, list | tuple)
    items = list(response) if many else [response]
    if not items:
        raise ValueError("no frequency response to plot")
    if many:
        labels = (
            list(labels) if labels is not None else [f"design {i + 1}" for i in range(len(items))]
        )
        colors = list(colors) if colors is not None else [f"C{i}" for i in range(len(items))]
        if len(labels) != len(items) or len(colors) != len(items):
            raise ValueError("labels and colors need one entry per curve")
    else:
        labels, colors = [label], [color or _BRANCH_COLOUR]
    if ax is None:
        _, ax = pyplot().subplots(figsize=(9, 5.5), layout="constrained")
    handles, markers = [], []
    for r, name, colour in zip(items, labels, colors, strict=True):
        df = r.to_dataframe()
        if y not in df.columns or y in ("stable", "regime"):
            raise ValueError(f"y must be a numeric column of to_dataframe(), got {y!r}")
        p = x_column(r, x)
        sp = r._special_columns()
        own = _draw_branch(ax, df, sp, p, y, colour)
        handles += [Line2D([], [], color=colour, label=name, **STABLE_LINE)] if many else own
        markers += _draw_special(ax, sp, p, y)
    if many:
        handles.append(Line2D([], [], color="0.3", label="unstable", **UNSTABLE_LINE))
    handles += markers
    first = items[0]
    p = x_column(first, x)
    if not many:
        h = first.hysteresis()
        scale = _y_scale(first, y)
        if scale is not None:
            handles += _draw_jumps(ax, h, scale, "ω̄" if p == "w" else p, _x_map(first, x))
        handles += _draw_off_branch(ax, h, first.branch.n_periods, _x_map(first, x))
    _dedupe_legend(ax, handles)
    lo = min(_x_map(r, x)(r.bounds[0]) for r in items)
    hi = max(_x_map(r, x)(r.bounds[1]) for r in items)
    pad = 0.01 * (hi - lo)
    ax.set_xlim(lo - pad, hi + pad)
    names = {"w": "frequency ratio ω̄ = ω_m / ω_n", "rpm": "pinion speed (rpm)"}
    ax.set_xlabel(names.get(p, p))
    ax.set_ylabel(LABELS.get(y, y))
    ax.grid(True, alpha=0.3)
    gear = first.gear
    if not many and gear is not None and first.parameter == "w":
        per_w = float(gear.pinion_rpm(1.0))
        if x == "w":
            top = ax.secondary_xaxis("top", functions=(lambda w: w * per_w, lambda r: r / per_w))
            top.set_xlabel("pinion speed (rpm)")
        else:
            top = ax.secondary_xaxis("top", functions=(lambda r: r / per_w, lambda w: w * per_w))
            top.set_xlabel("frequency ratio ω̄")
        if y == "amplitude":
            um = float(gear.half_backlash) * 1e6
            right = ax.secondary_yaxis("right", functions=(lambda a: a * um, lambda d: d / um))
            right.set_ylabel("DTE amplitude (µm)")
    if title is None and not many:
        title = title_of(first)
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def _x_map(response, x: str):
    """ω̄ → the x axis' value (identity, or pinion rpm)."""
    if x == "rpm":
        per_w = float(response.gear.pinion_rpm(1.0))
        return lambda w: w * per_w
    return lambda w: w


def _dedupe_legend(ax, handles) -> None:
    seen, kept = set(), []
    for h in handles:
        if h.get_label() not in seen:
            seen.add(h.get_label())
            kept.append(h)
    ax.legend(handles=kept, loc="upper right", fontsize=8, framealpha=0.9)
