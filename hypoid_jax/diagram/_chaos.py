"""Non-periodic motion: Poincaré sweeps, a Lyapunov-exponent scan, and chaos windows.

The Poincaré (stroboscopic) bifurcation diagram is a brute-force up-sweep and down-sweep in
ω̄ (:func:`hypoid_jax.response._sweep.sweep`): X(kT) of the recorded periods against ω̄, with the
smallest period detected there. At every `every`-th sweep frequency, the largest Lyapunov
exponent of the attractor each sweep settled on is computed by the QR method over
`n_periods` forcing periods (:func:`hypoid_jax.engine._lyapunov.lyapunov_exponents`, batched with
vmap), with the check |Σλ − div| (the flow's divergence: −2ζ for one degree of freedom, so the
check is |λ1 + λ2 + 2ζ| there; the whole spectrum of 2n exponents for n degrees of freedom).

A frequency is labelled

- "periodic" where the sweep found a period p ≤ p_max there,
- "chaotic" where it found none, λ1 > threshold and the sum check holds,
- "quasi_periodic" (n > 1 degrees of freedom only) where it found none, the sum check
  holds, and :func:`hypoid_jax.classify_response`'s rule holds
  (:func:`~hypoid_jax.diagram._quasi_periodic.is_quasi_periodic`: |λ1| < LAMBDA_ZERO,
  λ2 < −LAMBDA_ZERO and `curve_periods` Poincaré points, recorded from where the
  exponents' run ended, on one closed invariant curve): a torus born at a Neimark–Sacker
  point. One degree of freedom has no tori (its stroboscopic map is two-dimensional and
  area-contracting), and its labels are the three others, exactly as before;
- "unresolved" otherwise (no period ≤ p_max but λ1 ≤ threshold and no torus: a longer
  period, a slow transient near a bifurcation, or a failed check),

and a chaos window (quasi-periodic window) is a maximal run of consecutive scanned
frequencies where some sweep's attractor is chaotic (quasi-periodic).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..engine import RESULTS, Integrator, lyapunov_exponents, period_map, thread_map
from ..model import MdofModel, Model, coordinate_names, mesh_coordinate, mesh_velocity
from ..response import Sweep, sweep
from ._quasi_periodic import LAMBDA_ZERO, MIN_POINTS, invariant_curve, is_quasi_periodic

LABELS = ("periodic", "chaotic", "quasi_periodic", "unresolved")


def state_size(model) -> int:
    """Entries of the model's state: 2 for one degree of freedom ([X, X']), 2n for n."""
    return int(model.state_size) if isinstance(model, MdofModel) else 2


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
        sum_tol: largest accepted |Σλ − div| (|λ1 + λ2 + 2ζ| for one degree of freedom).
        batch: frequencies per vmapped call (static; the last batch is padded).
        curve_periods: n > 1 degrees of freedom: Poincaré points recorded (from where the
            exponents' run ended) for the closed-invariant-curve test of each row with
            λ1 ≈ 0 and λ2 < 0 (static; at least MIN_POINTS = 64).
    """

    every: int = 1
    n_periods: int = 400
    n_transient: int = 100
    threshold: float = 0.01
    sum_tol: float = 1e-6
    batch: int = 16
    curve_periods: int = 200

    def __post_init__(self):
        _positive(self, ("threshold", "sum_tol"), ("every", "batch", "n_transient"))
        if not _is_int(self.n_periods) or self.n_periods < 2:
            raise ValueError(f"n_periods must be an integer >= 2, got {self.n_periods!r}")
        if not _is_int(self.curve_periods) or self.curve_periods < MIN_POINTS:
            raise ValueError(
                f"curve_periods must be an integer >= {MIN_POINTS}, got {self.curve_periods!r}"
            )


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
        y0: the state the exponents were started from (the sweep's last strobe), (rows, d).
        exponents: the spectrum λ1 ≥ λ2 ≥ ... (d of them: 2 for one degree of freedom, 2n
            for n) per unit τ; a periodic orbit's are ln|μ_i| / (pT).
        lambda1_half: λ1 over the first half of the record (a convergence check).
        sum_error: |Σλ − div| (|λ1 + λ2 + 2ζ| for one degree of freedom).
        ok: every integration succeeded.
        label: "periodic", "chaotic", "quasi_periodic" (n > 1 only) or "unresolved" (see
            the module docstring).
        threshold: the λ1 threshold used.
        mesh_y0: [X, X'] (the mesh coordinate and its rate) of each start state (rows, 2);
            None: y0 itself (one degree of freedom).
        rotation_number: n > 1: the closed invariant curve's mean turn per period / 2π
            (signed) of each quasi-periodic row, NaN elsewhere; None for one degree of
            freedom.
        coordinates: n > 1: the names of the model's coordinates (the start state's columns
            in the table); () for one degree of freedom.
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
    mesh_y0: np.ndarray | None = None
    rotation_number: np.ndarray | None = None
    coordinates: tuple[str, ...] = ()

    def to_dataframe(self):
        """Columns: w, source, period, lambda1, lambda2, lambda1_half, sum_error, ok, label,
        X0, Xdot0 (the start state's mesh coordinate and rate); n > 1 degrees of freedom
        also: lambda3 ... lambda2n, rotation_number, and the whole start state
        (<coordinate>0, <coordinate>dot0 for each coordinate)."""
        import pandas as pd

        mesh = self.y0 if self.mesh_y0 is None else self.mesh_y0
        columns = {
            "w": self.w,
            "source": list(self.source),
            "period": self.period,
            "lambda1": self.exponents[:, 0],
            "lambda2": self.exponents[:, 1],
            "lambda1_half": self.lambda1_half,
            "sum_error": self.sum_error,
            "ok": self.ok,
            "label": list(self.label),
            "X0": mesh[:, 0],
            "Xdot0": mesh[:, 1],
        }
        if self.coordinates:
            for k in range(2, self.exponents.shape[1]):
                columns[f"lambda{k + 1}"] = self.exponents[:, k]
            columns["rotation_number"] = self.rotation_number
            n = len(self.coordinates)
            for k, name in enumerate(self.coordinates):
                columns[f"{name}0"] = self.y0[:, k]
                columns[f"{name}dot0"] = self.y0[:, n + k]
        return pd.DataFrame(columns)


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


@dataclasses.dataclass(frozen=True)
class QuasiPeriodicWindow:
    """A run of consecutive scanned ω̄ with a quasi-periodic attractor (a torus: n > 1).

    Attributes:
        w_lo, w_hi: first and last quasi-periodic scanned ω̄.
        edge_lo, edge_hi: the neighbouring scanned ω̄ outside it (as for a ChaosWindow).
        n_points: quasi-periodic scanned frequencies.
        rotation_min, rotation_max: the smallest and largest |rotation number| of its rows
            (turn per period / 2π of the invariant curve; near a Neimark–Sacker point it is
            the point's torus ratio).
        lambda2_max: the largest λ2 of its rows (< 0: the torus attracts).
        sources: which sweeps were quasi-periodic there ("up", "down").
    """

    w_lo: float
    w_hi: float
    edge_lo: float
    edge_hi: float
    n_points: int
    rotation_min: float
    rotation_max: float
    lambda2_max: float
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
def _lyapunov_batch(
    model, ws, y0s, n_periods: int, n_transient: int, integrator, with_final: bool = False
):
    def one(w, y0):
        ly = lyapunov_exponents(model.with_w(w), y0, n_periods, n_transient, integrator)
        half = ly.history[n_periods // 2 - 1]
        out = (ly.exponents, half, ly.sum_error, ly.result == RESULTS.successful)
        return (*out, ly.final_state) if with_final else out

    return jax.lax.map(lambda a: one(*a), (ws, y0s), batch_size=LANES)


@eqx.filter_jit
def _curve_batch(model, ws, y0s, n_record: int, integrator):
    """The strobes y(kT), k = 0..n_record − 1, from each state (and whether every period
    map succeeded)."""

    def one(w, y0):
        m = model.with_w(w)

        def step(carry, _):
            y, result = carry
            flow = period_map(m, y, 1, integrator)
            result = RESULTS.where(result == RESULTS.successful, flow.result, result)
            return (flow.y, result), y

        (_, result), ys = lax.scan(step, (y0, RESULTS.successful), None, length=n_record)
        return ys, result == RESULTS.successful

    return jax.lax.map(lambda a: one(*a), (ws, y0s), batch_size=LANES)


def _batched(function, ws: np.ndarray, ys: np.ndarray, b: int, *args):
    """function(ω̄ batch, state batch, *args) over batches of b rows (the last one padded
    by repeating its last row: one compilation), each output cut to the rows given and
    concatenated; None for no rows. The batches run in threads, one per CPU core."""

    def batch(i):
        wb, yb = ws[i : i + b], ys[i : i + b]
        pad = b - wb.size
        wb = np.concatenate([wb, np.repeat(wb[-1:], pad)])
        yb = np.concatenate([yb, np.repeat(yb[-1:], pad, axis=0)])
        out = function(jnp.asarray(wb), jnp.asarray(yb), *args)
        return [np.asarray(o)[: b - pad] for o in out]

    parts = thread_map(batch, range(0, ws.size, b))
    return [np.concatenate(p) for p in zip(*parts, strict=True)] if parts else None


def lyapunov_scan(
    model: Model,
    up: Sweep,
    down: Sweep,
    scan: ChaosScan,
    p_max: int,
    integrator: Integrator,
) -> LyapunovScan:
    """The Lyapunov spectrum of each sweep's attractor at every `scan.every`-th sweep
    frequency; for n > 1 degrees of freedom also the closed-curve test of the rows with
    λ1 ≈ 0 and λ2 < 0 (quasi-periodic labels)."""
    if state_size(model) > 2:
        return _lyapunov_scan_mdof(model, up, down, scan, p_max, integrator)
    rows = _scan_rows(up, down, scan.every)
    ws = np.array([r[0] for r in rows])
    y0s = np.array([r[3] for r in rows])
    out = _batched(
        lambda wb, yb: _lyapunov_batch(model, wb, yb, scan.n_periods, scan.n_transient, integrator),
        ws,
        y0s.reshape(len(rows), 2),
        scan.batch,
    )
    if out is None:
        exponents, halves, sum_error, ok = np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0)
    else:
        exponents, halves, sum_error, ok = out
    ok = ok.astype(bool)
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
        lambda1_half=halves,
        sum_error=sum_error,
        ok=ok,
        label=labels,
        threshold=float(scan.threshold),
    )


def _lyapunov_scan_mdof(
    model: MdofModel, up: Sweep, down: Sweep, scan: ChaosScan, p_max: int, integrator
) -> LyapunovScan:
    """The scan for n > 1 degrees of freedom: the whole spectrum (2n exponents), and the
    quasi-periodic label where classify_response's rule holds."""
    d = state_size(model)
    rows = _scan_rows(up, down, scan.every)
    ws = np.array([r[0] for r in rows], dtype=float)
    y0s = np.array([r[3] for r in rows], dtype=float).reshape(len(rows), d)

    def exponents_of(wb, yb):
        args = (scan.n_periods, scan.n_transient, integrator, True)
        return _lyapunov_batch(model, wb, yb, *args)

    out = _batched(exponents_of, ws, y0s, scan.batch)
    if out is None:
        exponents, halves, sum_error = np.zeros((0, d)), np.zeros(0), np.zeros(0)
        ok, finals = np.zeros(0, bool), np.zeros((0, d))
    else:
        exponents, halves, sum_error, ok, finals = out
        ok = ok.astype(bool)
    period = np.array([r[2] for r in rows], dtype=int)
    labels = [
        _label(int(p), float(e[0]), float(s), bool(o), scan)
        for p, e, s, o in zip(period, exponents, sum_error, ok, strict=True)
    ]
    rotation = np.full(len(rows), np.nan)
    candidates = np.array(
        [
            i
            for i, lab in enumerate(labels)
            if lab == "unresolved"
            and ok[i]
            and sum_error[i] < scan.sum_tol
            and abs(exponents[i, 0]) < LAMBDA_ZERO
            and exponents[i, 1] < -LAMBDA_ZERO
        ],
        dtype=int,
    )
    if candidates.size:

        def curve_of(wb, yb):
            return _curve_batch(model, wb, yb, scan.curve_periods, integrator)

        strobes, fine = _batched(curve_of, ws[candidates], finals[candidates], scan.batch)
        for i, pts, good in zip(candidates, strobes, fine, strict=True):
            curve = invariant_curve(pts)
            if bool(good) and np.all(np.isfinite(pts)) and is_quasi_periodic(exponents[i], curve):
                labels[i] = "quasi_periodic"
                rotation[i] = curve.rotation_number
    mesh = np.stack(
        [np.asarray(mesh_coordinate(model, y0s)), np.asarray(mesh_velocity(model, y0s))], axis=1
    )
    return LyapunovScan(
        w=ws,
        source=tuple(r[1] for r in rows),
        period=period,
        y0=y0s,
        exponents=exponents,
        lambda1_half=halves,
        sum_error=sum_error,
        ok=ok,
        label=tuple(labels),
        threshold=float(scan.threshold),
        mesh_y0=mesh.reshape(len(rows), 2),
        rotation_number=rotation,
        coordinates=tuple(coordinate_names(model)),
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


def _label_runs(scan: LyapunovScan, label: str):
    """(w_lo, w_hi, edge_lo, edge_hi, n_points, rows) of each maximal run of consecutive
    scanned ω̄ where some sweep's attractor has the label; rows: (source, row index)."""
    ws = np.unique(scan.w)
    if ws.size == 0:
        return []
    hits = {float(w): [] for w in ws}
    for k, (w, src, lab) in enumerate(zip(scan.w, scan.source, scan.label, strict=True)):
        if lab == label:
            hits[float(w)].append((src, k))
    flags = np.array([bool(hits[float(w)]) for w in ws])
    runs = []
    i = 0
    while i < ws.size:
        if not flags[i]:
            i += 1
            continue
        j = i
        while j + 1 < ws.size and flags[j + 1]:
            j += 1
        runs.append(
            (
                float(ws[i]),
                float(ws[j]),
                float(ws[i - 1]) if i > 0 else float(ws[i]),
                float(ws[j + 1]) if j + 1 < ws.size else float(ws[j]),
                j - i + 1,
                [r for w in ws[i : j + 1] for r in hits[float(w)]],
            )
        )
        i = j + 1
    return runs


def chaos_windows(scan: LyapunovScan) -> list[ChaosWindow]:
    """Maximal runs of consecutive scanned ω̄ where some sweep's attractor is chaotic."""
    windows = []
    for w_lo, w_hi, edge_lo, edge_hi, n, rows in _label_runs(scan, "chaotic"):
        lam = np.array([float(scan.exponents[k, 0]) for _, k in rows])
        windows.append(
            ChaosWindow(
                w_lo=w_lo,
                w_hi=w_hi,
                edge_lo=edge_lo,
                edge_hi=edge_hi,
                n_points=n,
                lambda1_max=float(lam.max()),
                lambda1_mean=float(lam.mean()),
                sources=tuple(sorted({src for src, _ in rows})),
            )
        )
    return windows


def quasi_periodic_windows(scan: LyapunovScan) -> list[QuasiPeriodicWindow]:
    """Maximal runs of consecutive scanned ω̄ where some sweep's attractor is
    quasi-periodic (none for one degree of freedom)."""
    windows = []
    for w_lo, w_hi, edge_lo, edge_hi, n, rows in _label_runs(scan, "quasi_periodic"):
        rot = np.abs(np.array([float(scan.rotation_number[k]) for _, k in rows]))
        lam2 = np.array([float(scan.exponents[k, 1]) for _, k in rows])
        windows.append(
            QuasiPeriodicWindow(
                w_lo=w_lo,
                w_hi=w_hi,
                edge_lo=edge_lo,
                edge_hi=edge_hi,
                n_points=n,
                rotation_min=float(rot.min()),
                rotation_max=float(rot.max()),
                lambda2_max=float(lam2.max()),
                sources=tuple(sorted({src for src, _ in rows})),
            )
        )
    return windows
