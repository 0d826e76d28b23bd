"""Non-periodic motion: Poincaré sweeps, a Lyapunov-exponent scan, and chaos windows.

The Poincaré (stroboscopic) bifurcation diagram is a brute-force up-sweep and down-sweep in
ω̄ (:func:`hypoid_jax.response._sweep.sweep`): X(kT) of the recorded periods against ω̄, with the
smallest period detected there. At every `every`-th sweep frequency, the largest Lyapunov
exponent of the attractor each sweep settled on is computed by the QR method over
`n_periods` forcing periods (:func:`hypoid_jax.engine._lyapunov.lyapunov_exponents`, batched with
vmap), with the check |λ1 + λ2 + 2ζ| (the flow's divergence is −2ζ).

A frequency is labelled

- "periodic" where the sweep found a period p ≤ p_max there,
- "chaotic" where it found none, λ1 > threshold and the sum check holds,
- "unresolved" otherwise (no period ≤ p_max but λ1 ≤ threshold: a longer period, a slow
  transient near a bifurcation, or a failed check),

and a chaos window is a maximal run of consecutive scanned frequencies where some sweep's
attractor is chaotic.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..engine import RESULTS, Integrator, lyapunov_exponents
from ..model import Model
from ..response import Sweep, sweep

LABELS = ("periodic", "chaotic", "unresolved")


@dataclasses.dataclass(frozen=True)
class SweepSettings:
    """The brute-force up/down sweeps (Poincaré diagram).

    Attributes:
        step: ω̄ step of the sweep grid (from w_min to w_max).
        n_transient: forcing periods settled at each ω̄ before recording.
        n_record: forcing periods recorded at each ω̄ (strobes; ≥ the largest period).
        tol: max-norm tolerance of the period test on the strobes.
    """

    step: float = 0.02
    n_transient: int = 200
    n_record: int = 32
    tol: float = 1e-6

    def __post_init__(self):
        _positive(self, ("step", "tol"), ("n_transient", "n_record"))

    def frequencies(self, w_min: float, w_max: float) -> np.ndarray:
        return step_grid(w_min, w_max, self.step)


LANES = 4  # integrations vmapped together: a vmapped batch runs as long as its slowest
# member (chaotic ones switch most), so 16 frequencies in lax.map batches of 4 take half
# the time of one vmap of 16 (0.43 vs 0.88 s, same numbers bit for bit; 1 at a time differs
# by rounding, which chaos amplifies to ~6e-3 in λ1, and was not taken)


def step_grid(w_min: float, w_max: float, step: float) -> np.ndarray:
    """Evenly spaced ω̄ from w_min to w_max, about `step` apart (at least the two ends)."""
    n = max(2, int(round((w_max - w_min) / step)) + 1)
    return np.round(np.linspace(w_min, w_max, n), 12)  # 0.58, not 0.5800000000000001


@dataclasses.dataclass(frozen=True)
class ChaosScan:
    """The Lyapunov scan on the sweep grid.

    Attributes:
        every: scan every k-th sweep frequency.
        n_periods: forcing periods over which the exponents are averaged (static).
        n_transient: extra settling periods from the sweep's state (static).
        threshold: λ1 (per unit τ = ω_n t) above which non-periodic motion counts as chaos.
        sum_tol: largest accepted |λ1 + λ2 + 2ζ|.
        batch: frequencies per vmapped call (static; the last batch is padded).
    """

    every: int = 1
    n_periods: int = 400
    n_transient: int = 100
    threshold: float = 0.01
    sum_tol: float = 1e-6
    batch: int = 16

    def __post_init__(self):
        _positive(self, ("threshold", "sum_tol"), ("every", "batch", "n_transient"))
        if not _is_int(self.n_periods) or self.n_periods < 2:
            raise ValueError(f"n_periods must be an integer >= 2, got {self.n_periods!r}")


def _is_int(v) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def _positive(settings, floats, ints) -> None:
    """Plain ValueErrors for settings that cannot work (before anything is computed)."""
    for name in floats:
        v = getattr(settings, name)
        ok = isinstance(v, int | float | np.floating) and not isinstance(v, bool)
        if not (ok and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    for name in ints:
        v = getattr(settings, name)
        if not _is_int(v) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class LyapunovScan:
    """Largest Lyapunov exponents along the sweeps, one row per (ω̄, sweep).

    Attributes:
        w: ω̄ of each row.
        source: "up" or "down" (the sweep whose attractor it is), "both" when the two
            sweeps settled on the same periodic orbit there.
        period: the period the sweep detected there (0: none ≤ p_max).
        y0: the state the exponents were started from (the sweep's last strobe).
        exponents: (λ1, λ2) per unit τ; a periodic orbit's are ln|μ_i| / (pT).
        lambda1_half: λ1 over the first half of the record (a convergence check).
        sum_error: |λ1 + λ2 + 2ζ|.
        ok: every integration succeeded.
        label: "periodic", "chaotic" or "unresolved" (see the module docstring).
        threshold: the λ1 threshold used.
    """

    w: np.ndarray
    source: tuple[str, ...]
    period: np.ndarray
    y0: np.ndarray
    exponents: np.ndarray
    lambda1_half: np.ndarray
    sum_error: np.ndarray
    ok: np.ndarray
    label: tuple[str, ...]
    threshold: float

    def to_dataframe(self):
        """Columns: w, source, period, lambda1, lambda2, lambda1_half, sum_error, ok, label,
        X0, Xdot0 (the start state)."""
        import pandas as pd

        return pd.DataFrame(
            {
                "w": self.w,
                "source": list(self.source),
                "period": self.period,
                "lambda1": self.exponents[:, 0],
                "lambda2": self.exponents[:, 1],
                "lambda1_half": self.lambda1_half,
                "sum_error": self.sum_error,
                "ok": self.ok,
                "label": list(self.label),
                "X0": self.y0[:, 0],
                "Xdot0": self.y0[:, 1],
            }
        )


@dataclasses.dataclass(frozen=True)
class ChaosWindow:
    """A run of consecutive scanned ω̄ with a chaotic attractor.

    Attributes:
        w_lo, w_hi: first and last chaotic scanned ω̄.
        edge_lo, edge_hi: the neighbouring scanned ω̄ outside it (the window's true edges lie
            in [edge_lo, w_lo] and [w_hi, edge_hi]; equal to w_lo / w_hi at the range ends).
        n_points: chaotic scanned frequencies.
        lambda1_max, lambda1_mean: of the chaotic rows.
        sources: which sweeps were chaotic there ("up", "down").
    """

    w_lo: float
    w_hi: float
    edge_lo: float
    edge_hi: float
    n_points: int
    lambda1_max: float
    lambda1_mean: float
    sources: tuple[str, ...]


def poincare_sweeps(
    model: Model, ws, settings: SweepSettings, p_max: int, integrator: Integrator
) -> tuple[Sweep, Sweep]:
    """Up-sweep from rest at the low end, then down-sweep from where it ended."""
    n_record = max(settings.n_record, p_max + 1)
    return sweep(
        model,
        ws,
        direction="both",
        n_transient=settings.n_transient,
        n_record=n_record,
        p_max=p_max,
        tol=settings.tol,
        integrator=integrator,
    )


@eqx.filter_jit
def _lyapunov_batch(model, ws, y0s, n_periods: int, n_transient: int, integrator):
    def one(w, y0):
        ly = lyapunov_exponents(model.with_w(w), y0, n_periods, n_transient, integrator)
        half = ly.history[n_periods // 2 - 1]
        return ly.exponents, half, ly.sum_error, ly.result == RESULTS.successful

    return jax.lax.map(lambda a: one(*a), (ws, y0s), batch_size=LANES)


def lyapunov_scan(
    model: Model,
    up: Sweep,
    down: Sweep,
    scan: ChaosScan,
    p_max: int,
    integrator: Integrator,
) -> LyapunovScan:
    """λ1, λ2 of each sweep's attractor at every `scan.every`-th sweep frequency."""
    rows = _scan_rows(up, down, scan.every)
    ws = np.array([r[0] for r in rows])
    y0s = np.array([r[3] for r in rows])
    k, b = len(rows), scan.batch
    exps, halves, sums, oks = [], [], [], []
    for i in range(0, k, b):
        wb, yb = ws[i : i + b], y0s[i : i + b]
        pad = b - wb.size
        wb = np.concatenate([wb, np.repeat(wb[-1:], pad)])
        yb = np.concatenate([yb, np.repeat(yb[-1:], pad, axis=0)])
        e, h, s, ok = _lyapunov_batch(
            model, jnp.asarray(wb), jnp.asarray(yb), scan.n_periods, scan.n_transient, integrator
        )
        n = b - pad
        exps.append(np.asarray(e)[:n])
        halves.append(np.asarray(h)[:n])
        sums.append(np.asarray(s)[:n])
        oks.append(np.asarray(ok)[:n])
    exponents = np.concatenate(exps) if exps else np.zeros((0, 2))
    sum_error = np.concatenate(sums) if sums else np.zeros(0)
    ok = np.concatenate(oks).astype(bool) if oks else np.zeros(0, bool)
    period = np.array([r[2] for r in rows], dtype=int)
    labels = tuple(
        _label(int(p), float(e[0]), float(s), bool(o), scan)
        for p, e, s, o in zip(period, exponents, sum_error, ok, strict=True)
    )
    return LyapunovScan(
        w=ws,
        source=tuple(r[1] for r in rows),
        period=period,
        y0=y0s.reshape(-1, 2),
        exponents=exponents,
        lambda1_half=np.concatenate(halves) if halves else np.zeros(0),
        sum_error=sum_error,
        ok=ok,
        label=labels,
        threshold=float(scan.threshold),
    )


def _label(period: int, lam1: float, sum_error: float, ok: bool, scan: ChaosScan) -> str:
    if period > 0:
        return "periodic"
    if ok and lam1 > scan.threshold and sum_error < scan.sum_tol:
        return "chaotic"
    return "unresolved"


def _scan_rows(up: Sweep, down: Sweep, every: int):
    """(w, source, period, y0) per scanned frequency and sweep, in increasing ω̄."""
    w_up = np.asarray(up.ws)
    order_dn = np.argsort(np.asarray(down.ws))
    w_dn = np.asarray(down.ws)[order_dn]
    strobe_up, strobe_dn = np.asarray(up.strobe), np.asarray(down.strobe)[order_dn]
    p_up, p_dn = np.asarray(up.period), np.asarray(down.period)[order_dn]
    rows = []
    for i in range(0, w_up.size, max(1, int(every))):
        w = float(w_up[i])
        j = int(np.argmin(np.abs(w_dn - w)))
        a, b = strobe_up[i], strobe_dn[j]
        same = p_up[i] > 0 and p_up[i] == p_dn[j] and _same_orbit(a, b, int(p_up[i]))
        if same:
            rows.append((w, "both", int(p_up[i]), a[-1]))
            continue
        rows.append((w, "up", int(p_up[i]), a[-1]))
        rows.append((w, "down", int(p_dn[j]), b[-1]))
    return rows


def _same_orbit(a, b, p: int, tol: float = 1e-4) -> bool:
    return bool(np.min(np.max(np.abs(b[:p] - a[-1][None, :]), axis=1)) < tol)


def chaos_windows(scan: LyapunovScan) -> list[ChaosWindow]:
    """Maximal runs of consecutive scanned ω̄ where some sweep's attractor is chaotic."""
    ws = np.unique(scan.w)
    if ws.size == 0:
        return []
    chaotic = {float(w): [] for w in ws}
    for w, src, lab, e in zip(scan.w, scan.source, scan.label, scan.exponents, strict=True):
        if lab == "chaotic":
            chaotic[float(w)].append((src, float(e[0])))
    flags = np.array([bool(chaotic[float(w)]) for w in ws])
    windows = []
    i = 0
    while i < ws.size:
        if not flags[i]:
            i += 1
            continue
        j = i
        while j + 1 < ws.size and flags[j + 1]:
            j += 1
        rows = [r for w in ws[i : j + 1] for r in chaotic[float(w)]]
        lam = np.array([r[1] for r in rows])
        windows.append(
            ChaosWindow(
                w_lo=float(ws[i]),
                w_hi=float(ws[j]),
                edge_lo=float(ws[i - 1]) if i > 0 else float(ws[i]),
                edge_hi=float(ws[j + 1]) if j + 1 < ws.size else float(ws[j]),
                n_points=j - i + 1,
                lambda1_max=float(lam.max()),
                lambda1_mean=float(lam.mean()),
                sources=tuple(sorted({r[0] for r in rows})),
            )
        )
        i = j + 1
    return windows
