"""Engine-level validation of the frequency-response machinery against independent truth.

- κ ≡ 1 without contact loss: the branch is the closed-form linear response at every point,
  has no folds, and its grazing points are the closed-form grazing frequencies.
- κ time-varying without contact loss: the period doublings are the edges of the principal
  damped-Hill instability tongue, from SciPy Floquet multipliers of Y'' + 2ζY' + κY = 0.
- The reference set: stable points attract long transients, brute-force up/down sweeps land
  on the stable segments and jump where they end (folds, period doublings), the special
  points do not depend on the step size or the tolerances, and vmap over parameter sets
  equals one-by-one runs.

Every jitted kernel is module-level and wrapped in `eqx.debug.assert_max_traces`, and every
setting that differs between tests is an array (traced), so each kernel compiles once. All
models have one stiffness and two STE harmonics (κ ≡ 1 is a zero-amplitude harmonic, which
is exactly κ = 1 in floating point) so array shapes never change.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import hypoid_jax as hj
from hypoid_jax.continuation._bifurcation import FOLD, GRAZING_LOSS, PEAK, PERIOD_DOUBLING
from hypoid_jax.continuation._loop import continue_orbit
from hypoid_jax.continuation._settings import Continuation
from hypoid_jax.response._sweep import find_jumps, sweep

try:  # special points are computed inside the continuation loop in the current engine
    from hypoid_jax.continuation._branch import special_points
except ImportError:  # pragma: no cover - older engine layout
    from hypoid_jax.continuation._bifurcation import special_points


def _a(x):
    return jnp.asarray(x, dtype=float)


CAPACITY = 512
BASE_INTEGRATOR = hj.Integrator(rtol=_a(1e-10), atol=_a(1e-12))
TIGHT_INTEGRATOR = hj.Integrator(rtol=_a(1e-12), atol=_a(1e-14))


def settings(lo, hi, ds_max=0.15, integrator=BASE_INTEGRATOR, newton_tol=1e-9) -> Continuation:
    """Continuation settings whose varying values are arrays (one compilation for all)."""
    return Continuation(
        bounds=(_a(lo), _a(hi)),
        ds_max=_a(ds_max),
        capacity=CAPACITY,
        rtol=_a(newton_tol),
        atol=_a(newton_tol),
        integrator=integrator,
    )


# -- jitted kernels (one compilation each per session) --------------------------------------
def _settle(model, y0, n, integrator):
    return hj.settle(model, y0, n, 1, integrator)


def _branch(model, s, cont):
    b = continue_orbit(model, s, 1, cont)
    return b, special_points(b, cont)


def _branches(models, s, cont):
    return jax.vmap(lambda m, s_: _branch(m, s_, cont))(models, s)


settle = eqx.filter_jit(eqx.debug.assert_max_traces(_settle, max_traces=1))
branch = eqx.filter_jit(eqx.debug.assert_max_traces(_branch, max_traces=1))
branches = eqx.filter_jit(eqx.debug.assert_max_traces(_branches, max_traces=1))


def settled_state(model, n=200, y0=None):
    y0 = hj.static_equilibrium(model) if y0 is None else _a(y0)
    y, result = settle(model, y0, jnp.asarray(n), BASE_INTEGRATOR)
    assert result == hj.RESULTS.successful
    return y


def as_numpy(b, sp) -> dict:
    """The valid rows of a branch and its special points, as NumPy arrays."""
    n, k = int(b.n), int(sp.n)
    return dict(
        n=n,
        result=b.result,
        u=np.asarray(b.u[:n]),
        tangent=np.asarray(b.tangent[:n]),
        stable=np.asarray(b.stable[:n]),
        mu=np.asarray(b.multipliers[:n]),
        amp=np.asarray(b.measures.amplitude[:n]),
        x_min=np.asarray(b.measures.x_min[:n]),
        regime=np.asarray(b.measures.regime[:n]),
        det_error=np.asarray(b.det_error[:n]),
        sp_kind=np.asarray(sp.kind[:k]),
        sp_index=np.asarray(sp.index[:k]),
        sp_u=np.asarray(sp.u[:k]),
        sp_amp=np.asarray(sp.measures.amplitude[:k]),
        sp_converged=np.asarray(sp.converged[:k]),
    )


def run_branch(model, s, cont) -> dict:
    b, sp = branch(model, _a(s), cont)
    out = as_numpy(b, sp)
    assert out["result"] == hj.RESULTS.successful, out["result"]
    assert out["sp_converged"].all()
    return out


def special_w(br, kind) -> np.ndarray:
    return br["sp_u"][br["sp_kind"] == kind, 2]


# -- closed-form linear response (κ ≡ 1, X > 1 throughout) ----------------------------------
# In drive-flank contact fb(X) = X − 1, so Y = X − 1 obeys the linear oscillator
#     Y'' + 2ζY' + Y = F̄m + Σ ω̄² n² ē_n cos(n ω̄ τ + ψ_n),
# whose only periodic solution (ζ > 0) is, in the mesh phase θ = ω̄ τ,
#     Y = F̄m + S(θ),  S(θ) = Re Σ H_n e^{i n θ},  H_n = ω̄² n² ē_n e^{iψ_n}/(1 − n²ω̄² + 2iζ n ω̄).
# So X(0) = 1 + F̄m + Re ΣH_n, X'(0) = dX/dτ = Re Σ i n ω̄ H_n, the amplitude is
# (max S − min S)/2 (= |H_1| for a single harmonic), and x_min = 1 + F̄m + min S: contact is
# lost where the oscillation's downward excursion −min S reaches the mean-load margin F̄m.
LIN_ZETA, LIN_STE = 0.05, [[0.05, 0.3], [0.01, 1.1]]


def linear_model(w, Fm):
    return hj.Model.create(zeta=LIN_ZETA, Fm=Fm, w=w, stiffness=[[0.0, 0.0]], ste=LIN_STE)


def _harmonics(w):
    ste = np.asarray(LIN_STE)
    n = np.arange(1, ste.shape[0] + 1)
    h = w**2 * n**2 * ste[:, 0] * np.exp(1j * ste[:, 1])
    return n, h / (1 - (n * w) ** 2 + 2j * LIN_ZETA * n * w)


def linear_state(w, Fm):
    n, h = _harmonics(w)
    return np.array([1 + Fm + np.sum(h).real, np.sum(1j * n * w * h).real])


def linear_extremes(w):
    """(min S, max S) of the oscillating part: roots of S'(θ) by brentq on a fine grid."""
    n, h = _harmonics(w)

    def s(t):
        return np.sum(h * np.exp(1j * n * t)).real

    def ds(t):
        return np.sum(1j * n * h * np.exp(1j * n * t)).real

    grid = np.linspace(0, 2 * np.pi, 257)
    d = np.array([ds(t) for t in grid])
    roots = [
        brentq(ds, a, b, xtol=1e-15)
        for a, b, fa, fb in zip(grid, grid[1:], d, d[1:], strict=False)
        if fa * fb < 0
    ]
    values = [s(t) for t in roots]
    return min(values), max(values)


def linear_amplitude(w):
    lo, hi = linear_extremes(w)
    return 0.5 * (hi - lo)


def grazing_frequencies(Fm, lo, hi, n_grid=400):
    """ω̄ in [lo, hi] where x_min = 1 + F̄m + min S = 1 (brentq on the closed form)."""

    def g(w):
        return Fm + linear_extremes(w)[0]

    ws = np.linspace(lo, hi, n_grid)
    gs = np.array([g(w) for w in ws])
    return np.array(
        [
            brentq(g, a, b, xtol=1e-14)
            for a, b, ga, gb in zip(ws, ws[1:], gs, gs[1:], strict=False)
            if ga * gb < 0
        ]
    )


@pytest.fixture(scope="module")
def linear_branch():
    Fm, w0 = 2.0, 0.2
    return Fm, run_branch(linear_model(w0, Fm), linear_state(w0, Fm), settings(0.2, 2.0))


def test_linear_branch_is_the_closed_form(linear_branch):
    Fm, br = linear_branch
    w = br["u"][:, 2]
    assert br["n"] > 10 and w[-1] > 2.0
    truth = np.array([linear_state(x, Fm) for x in w])
    amp = np.array([linear_amplitude(x) for x in w])
    # Points are accurate to the Newton step test (atol + rtol·|u| = 1e-9·(1 + |u|∞)) in
    # [s, ω̄]; compared at the point's own ω̄, an error δ in ω̄ shows up as (ds/dω̄)·δ where
    # the branch is steep, so the bound carries the closed-form slope.
    h = 1e-6
    slope = np.array([(linear_state(x + h, Fm) - linear_state(x - h, Fm)) / (2 * h) for x in w])
    amp_slope = np.array([(linear_amplitude(x + h) - linear_amplitude(x - h)) / (2 * h) for x in w])
    newton = 1e-9 * (1 + np.max(np.abs(br["u"]), axis=1))
    assert np.all(np.abs(br["u"][:, :2] - truth) <= 2 * newton[:, None] * (1 + np.abs(slope)))
    assert np.all(np.abs(br["amp"] - amp) <= 2 * newton * (1 + np.abs(amp_slope)) + 1e-10)
    assert np.all(br["x_min"] > 1) and np.all(br["regime"] == hj.NO_IMPACT)
    # No folds: ω̄ increases monotonically along the branch and no fold is reported.
    assert np.all(br["tangent"][:, 2] > 0) and np.all(np.diff(w) > 0)
    assert FOLD not in br["sp_kind"]
    assert np.all(br["det_error"] < 1e-8)


def test_linear_grazing_points_are_the_closed_form():
    Fm, w0 = 0.3, 0.2
    br = run_branch(linear_model(w0, Fm), linear_state(w0, Fm), settings(0.2, 2.0))
    truth = grazing_frequencies(Fm, 0.2, 2.0)
    assert truth.size == 2  # either side of the primary resonance
    found = np.sort(special_w(br, GRAZING_LOSS))
    assert found.size == 2
    np.testing.assert_allclose(found, truth, rtol=0, atol=1e-7)
    # Wherever contact is kept the orbit is the linear one (contact loss only in between).
    keep = br["x_min"] > 1
    assert keep.sum() > 10 and (~keep).sum() > 0
    w = br["u"][keep, 2]
    assert np.all((w < truth[0] + 1e-9) | (w > truth[1] - 1e-9))
    np.testing.assert_allclose(
        br["u"][keep, :2], [linear_state(x, Fm) for x in w], rtol=0, atol=1e-8
    )


# -- time-varying stiffness without contact loss: the damped Hill equation -------------------
HILL_ZETA, HILL_A, HILL_W = 0.02, 0.3, (1.5, 2.5)


def hill_model(w):
    return hj.Model.create(
        zeta=HILL_ZETA, Fm=1.0, w=w, stiffness=[[HILL_A, 0.0]], ste=[[1e-3, 0.0], [0.0, 0.0]]
    )


def hill_monodromy(w):
    """Φ(T) of Y'' + 2ζY' + (1 + a cos ω̄τ)Y = 0 by DOP853 on the fundamental matrix."""

    def rhs(t, z):
        phi = z.reshape(2, 2)
        a = np.array([[0.0, 1.0], [-(1 + HILL_A * np.cos(w * t)), -2 * HILL_ZETA]])
        return (a @ phi).ravel()

    sol = solve_ivp(rhs, (0, 2 * np.pi / w), np.eye(2).ravel(), "DOP853", rtol=1e-13, atol=1e-14)
    return sol.y[:, -1].reshape(2, 2)


def hill_pd(w):
    """det(Φ + I) = (1 + μ1)(1 + μ2): zero where a multiplier passes through −1."""
    return np.linalg.det(hill_monodromy(w) + np.eye(2))


def test_period_doublings_are_the_hill_tongue_edges():
    w0 = HILL_W[0]
    model = hill_model(w0)
    br = run_branch(model, settled_state(model, 600), settings(*HILL_W))
    assert np.all(br["x_min"] > 1) and np.all(br["regime"] == hj.NO_IMPACT)
    ws = np.linspace(*HILL_W, 101)
    f = np.array([hill_pd(w) for w in ws])
    truth = np.array(
        [
            brentq(hill_pd, a, b, xtol=1e-14)
            for a, b, fa, fb in zip(ws, ws[1:], f, f[1:], strict=False)
            if fa * fb < 0
        ]
    )
    assert truth.size == 2 and truth[0] < 2 < truth[1]  # the principal tongue around ω̄ = 2
    found = np.sort(special_w(br, PERIOD_DOUBLING))
    np.testing.assert_allclose(found, truth, rtol=0, atol=1e-6)
    # Stability along the whole branch is Hill's: unstable exactly inside the tongue.
    w = br["u"][:, 2]
    inside = (w > truth[0]) & (w < truth[1])
    np.testing.assert_array_equal(br["stable"], ~inside)
    for i in np.linspace(0, br["n"] - 1, 6).astype(int):
        mu = np.sort_complex(np.linalg.eigvals(hill_monodromy(w[i])))
        np.testing.assert_allclose(np.sort_complex(br["mu"][i]), mu, rtol=0, atol=1e-7)


# -- the reference set ----------------------------------------------------------------------
REF_RANGE = (0.2, 2.0)


def reference_model(w=REF_RANGE[0], Fm=None):
    m = hj.reference_gear().to_model(w)
    return m if Fm is None else eqx.tree_at(lambda x: x.Fm, m, _a(Fm))


@pytest.fixture(scope="module")
def reference():
    model = reference_model()
    return run_branch(model, settled_state(model), settings(*REF_RANGE))


def stable_segments(br) -> list[dict]:
    """Maximal runs of stable points, each closed by the special points where it ends.

    A run ends at a fold (a multiplier through +1) or a period doubling (through −1), or at
    the continuation bounds (end kind None); the refined end points are added to the run,
    so `lo`/`hi` are the ω̄ where the stable orbit ceases to exist or to be stable. `rows`
    are the branch rows of the run.
    """
    w, amp, stable = br["u"][:, 2], br["amp"], br["stable"]
    segments, i = [], 0
    while i < br["n"]:
        if not stable[i]:
            i += 1
            continue
        j = i
        while j + 1 < br["n"] and stable[j + 1]:
            j += 1
        ws, amps, ends = list(w[i : j + 1]), list(amp[i : j + 1]), []
        for bracket in (i, j + 1):  # special points between rows (i − 1, i) and (j, j + 1)
            hit = np.nonzero(
                (br["sp_index"] == bracket) & np.isin(br["sp_kind"], (FOLD, PERIOD_DOUBLING))
            )[0]
            ends.append(int(br["sp_kind"][hit[0]]) if hit.size else None)
            if hit.size:
                ws.append(br["sp_u"][hit[0], 2])
                amps.append(br["sp_amp"][hit[0]])
        if w[j] < w[i]:  # the run was traversed towards decreasing ω̄
            ends = ends[::-1]
        order = np.argsort(ws)
        ws, amps = np.asarray(ws)[order], np.asarray(amps)[order]
        segments.append(
            dict(w=ws, amp=amps, lo=ws[0], hi=ws[-1], lo_end=ends[0], hi_end=ends[1], rows=(i, j))
        )
        i = j + 1
    return segments


def label_sweep(sw, segments, tol=0.03):
    """For each swept ω̄ the stable segment whose amplitude the sweep shows, or None."""
    labels = []
    for w, a in zip(np.asarray(sw.ws), np.asarray(sw.amplitude), strict=True):
        best, err = None, np.inf
        for k, seg in enumerate(segments):
            if seg["lo"] <= w <= seg["hi"]:
                e = abs(np.interp(w, seg["w"], seg["amp"]) - a)
                if e < err:
                    best, err = k, e
        labels.append(best if err <= tol * (1 + a) else None)
    return labels


def check_sweep_follows_branch(sw, segments):
    """The sweep stays on each stable segment until it ends and leaves it only there.

    Returns the sequence of visited segments. Jumps at folds must be immediate (the next
    ω̄ already on another stable segment); after a period doubling the sweep may be off
    every period-1 segment (period-2 and chaotic windows) for a while.
    """
    ws, labels = np.asarray(sw.ws), label_sweep(sw, segments)
    up = sw.direction == "up"
    h = np.max(np.abs(np.diff(ws)))
    on = [i for i, lab in enumerate(labels) if lab is not None]
    visited = [labels[on[0]]]
    for i, j in zip(on, on[1:], strict=False):
        seg = segments[labels[i]]
        end, end_kind = (seg["hi"], seg["hi_end"]) if up else (seg["lo"], seg["lo_end"])
        if labels[j] == labels[i]:
            continue
        # Left segment labels[i] between ws[i] and ws[j]: its end must lie in that gap.
        assert min(ws[i], ws[j]) - 1e-12 <= end <= max(ws[i], ws[j]) + 1e-12, (ws[i], ws[j], end)
        if end_kind == FOLD:
            assert j == i + 1, f"jump after the fold at {end} not immediate ({ws[i]}→{ws[j]})"
        visited.append(labels[j])
    # Never leave a segment early: a point whose successor is inside the same segment (by
    # more than one step) keeps the label.
    for i in range(len(ws) - 1):
        if labels[i] is None:
            continue
        seg = segments[labels[i]]
        inside = ws[i + 1] < seg["hi"] - h if up else ws[i + 1] > seg["lo"] + h
        if inside:
            assert labels[i + 1] == labels[i], (ws[i], ws[i + 1], labels[i], labels[i + 1])
    return visited


def segment_at(segments, w, *, kind_lo=None, kind_hi=None):
    """Index of the stable segment covering w (with the given end kinds, if any)."""
    hits = [
        k
        for k, s in enumerate(segments)
        if s["lo"] < w < s["hi"]
        and (kind_lo is None or s["lo_end"] == kind_lo)
        and (kind_hi is None or s["hi_end"] == kind_hi)
    ]
    assert len(hits) == 1, hits
    return hits[0]


def first_row(br, segment, lo, hi) -> int:
    """The first branch row of a stable segment with lo < ω̄ < hi."""
    rows = np.arange(segment["rows"][0], segment["rows"][1] + 1)
    w = br["u"][rows, 2]
    return int(rows[(w > lo) & (w < hi)][0])


def test_reference_branch_checks(reference):
    br = reference
    assert br["u"][-1, 2] > REF_RANGE[1]
    assert np.all(br["det_error"] < 1e-8)
    folds = np.sort(special_w(br, FOLD))
    pds = np.sort(special_w(br, PERIOD_DOUBLING))
    # The source paper's picture: bent primary resonance (fold ≈ 0.80), a bent
    # super-harmonic resonance near ω̄ ≈ 0.42, and period doubling windows.
    assert folds.size == 6 and pds.size == 4
    assert abs(folds[-1] - 0.8025) < 1e-3


def test_stable_points_attract_long_transients(reference):
    """~8 stable points spread over the range (one or two per stable segment, all with
    max|μ| < 0.9 so that 300 periods contract a 1e-3 perturbation below 1e-13)."""
    br = reference
    rho = np.max(np.abs(br["mu"]), axis=1)
    candidates = np.nonzero(br["stable"] & (rho < 0.9))[0]
    picks = candidates[np.linspace(0, candidates.size - 1, 8).astype(int)]
    runs = [seg["rows"] for seg in stable_segments(br)]
    covered = {k for i in picks for k, (a, b) in enumerate(runs) if a <= i <= b}
    assert len(covered) >= 4
    for i in picks:
        model = reference_model(br["u"][i, 2])
        s = br["u"][i, :2]
        y = settled_state(model, 300, s + 1e-3 * np.array([1.0, -1.0]))
        np.testing.assert_allclose(np.asarray(y), s, rtol=0, atol=1e-6)


def test_reference_segments_are_physical(reference):
    """The stable period-1 segments and how each ends (documents the physics)."""
    seg = stable_segments(reference)
    pd, fold = PERIOD_DOUBLING, FOLD
    expected = [
        (0.2, None, 0.4412, fold),  # A: below the super-harmonic resonance (near ω̄ = 1/2)
        (0.4014, fold, 0.5307, pd),  # B: its upper branch, period doubles at 0.531
        (0.6142, pd, 0.6406, fold),  # C: after the period-doubling window 0.531–0.614
        (0.5251, fold, 0.8025, fold),  # D: upper primary-resonance branch (back-flank impacts)
        (0.5935, fold, 1.1790, pd),  # E: lower branch past the primary resonance
        (1.8033, pd, None, None),  # F: after the period-doubling window 1.179–1.803
    ]
    assert len(seg) == len(expected)
    for s, (lo, lo_end, hi, hi_end) in zip(seg, expected, strict=True):
        assert abs(s["lo"] - lo) < 1e-4 and s["lo_end"] == lo_end
        assert s["hi"] > REF_RANGE[1] if hi is None else abs(s["hi"] - hi) < 1e-4
        assert s["hi_end"] == hi_end


# Brute-force sweeps: settings shared by all sweeps (one compilation per number of ω̄).
SWEEP = dict(n_transient=200, n_record=16, samples_per_period=64, integrator=BASE_INTEGRATOR)
N_FAST = 33
SWEEP_STEP = 0.0025


def grid_across(w0, fold, direction):
    """N_FAST sweep frequencies from w0 in steps of SWEEP_STEP, shifted so that the fold lies
    half a step from its neighbours: just past a fold the transient lingers near the fold's
    ghost for a time ~ 1/√|ω̄ − ω̄_fold|, longer than the sweep's transient."""
    sign = 1.0 if direction == "up" else -1.0
    offset = (sign * (fold - w0)) % SWEEP_STEP - 0.5 * SWEEP_STEP
    return w0 + sign * (offset + SWEEP_STEP * np.arange(N_FAST))


def test_up_sweep_jumps_down_at_the_primary_resonance_fold(reference):
    """Run-up over the primary resonance from the upper branch D: the response follows D to
    its fold (ω̄ ≈ 0.8025) and drops onto the lower branch E."""
    br, segments = reference, stable_segments(reference)
    d = segment_at(segments, 0.76, kind_hi=FOLD)
    i = first_row(br, segments[d], 0.75, 0.79)
    w0 = br["u"][i, 2]
    ws = grid_across(w0, segments[d]["hi"], "up")
    sw = sweep(reference_model(w0), ws, direction="up", y0=br["u"][i, :2], **SWEEP)
    assert np.all(sw.result == hj.RESULTS.successful)
    visited = check_sweep_follows_branch(sw, segments)
    e = segment_at(segments, 0.85)
    assert visited == [d, e]
    jump = find_jumps(sw)[0]
    fold = segments[d]["hi"]
    assert jump.w_before <= fold <= jump.w_after and jump.change < -2.0


def test_down_sweep_jumps_up_at_the_lower_branch_fold(reference):
    """Run-down from the lower branch E: the response follows E to its fold (ω̄ ≈ 0.5935)
    and jumps *up* onto the coexisting upper branch D (not onto the period-2 attractor of
    the window 0.531–0.614, which also coexists there)."""
    br, segments = reference, stable_segments(reference)
    e = segment_at(segments, 0.7, kind_hi=PERIOD_DOUBLING)
    i = first_row(br, segments[e], 0.615, 0.64)
    w0 = br["u"][i, 2]
    ws = grid_across(w0, segments[e]["lo"], "down")
    sw = sweep(reference_model(w0), ws, direction="down", y0=br["u"][i, :2], **SWEEP)
    visited = check_sweep_follows_branch(sw, segments)
    d = segment_at(segments, 0.7, kind_hi=FOLD)
    assert visited == [e, d]
    jump = find_jumps(sw)[0]
    fold = segments[e]["lo"]
    assert jump.w_after <= fold <= jump.w_before and jump.change > 0.2


@pytest.mark.slow
def test_full_range_sweeps_land_on_the_stable_branches(reference):
    """Run-up from rest at ω̄ = 0.2 to 2.0, then run-down, Δω̄ = 0.005.

    Up: A → (fold 0.441) B → (PD 0.531: period 2, cascade, chaos) → C (PD 0.614) →
    (fold 0.641) D → (fold 0.8025, the primary-resonance drop) E → (PD 1.179: period-2 and
    chaotic window) → F (PD 1.803).
    Down: F → (PD 1.803 … 1.179) E → (fold 0.5935, jump up) D → (fold 0.525) B → (fold
    0.401) A. C is only reached from below, through the period-doubling window.
    """
    segments = stable_segments(reference)
    ws = np.round(np.arange(REF_RANGE[0], REF_RANGE[1] + 1e-9, 0.005), 10)
    up, down = sweep(reference_model(), ws, direction="both", **SWEEP)
    names = "ABCDEF"
    assert [names[k] for k in check_sweep_follows_branch(up, segments)] == list("ABCDEF")
    assert [names[k] for k in check_sweep_follows_branch(down, segments)] == list("FEDBA")
    # Inside the period-doubling windows the sweep is not period-1.
    for sw in (up, down):
        w, p = np.asarray(sw.ws), np.asarray(sw.period)
        assert np.all(p[(w > 1.19) & (w < 1.79)] != 1)
    w, p = np.asarray(up.ws), np.asarray(up.period)
    assert np.all(p[(w > 0.535) & (w < 0.61)] != 1) and np.any(p[(w > 0.535) & (w < 0.61)] == 2)


# -- robustness of the special points --------------------------------------------------------
def assert_same_special_points(a, b, atol, peaks_may_differ=False):
    """Same special points of every kind, at the same ω̄ within atol.

    A resonance peak (a local maximum of the amplitude) can be missed when one continuation
    step brackets both it and a neighbouring kink of the amplitude (two local maxima of X
    exchanging the global maximum: dA/dη jumps from − to + there and falls back to − at the
    peak). The reference set has one such shallow peak, 6e-5 above the kink, at ω̄ ≈ 0.3403
    (SciPy shooting confirms it), which some step sequences resolve and others do not; with
    peaks_may_differ every peak found in both runs must still agree.
    """
    for kind in np.union1d(a["sp_kind"], b["sp_kind"]):
        wa, wb = np.sort(special_w(a, kind)), np.sort(special_w(b, kind))
        if kind == PEAK and peaks_may_differ:
            short, long_ = (wa, wb) if wa.size <= wb.size else (wb, wa)
            assert long_.size - short.size <= 1, (wa, wb)
            nearest = np.min(np.abs(short[:, None] - long_[None, :]), axis=1)
            np.testing.assert_array_less(nearest, atol)
            continue
        assert wa.size == wb.size, (kind, wa, wb)
        np.testing.assert_allclose(wa, wb, rtol=0, atol=atol, err_msg=f"kind {kind}")


def test_fold_count_does_not_depend_on_the_step(reference):
    model = reference_model()
    half = run_branch(model, settled_state(model), settings(*REF_RANGE, ds_max=0.075))
    assert half["n"] > reference["n"]
    assert np.sum(half["sp_kind"] == FOLD) == np.sum(reference["sp_kind"] == FOLD) == 6
    assert_same_special_points(reference, half, 1e-7, peaks_may_differ=True)


def test_special_points_do_not_move_with_tighter_tolerances(reference):
    model = reference_model()
    cont = settings(*REF_RANGE, integrator=TIGHT_INTEGRATOR, newton_tol=1e-10)
    tight = run_branch(model, settled_state(model), cont)
    assert_same_special_points(reference, tight, 1e-6, peaks_may_differ=True)


# -- vmap over parameter sets ----------------------------------------------------------------
def check_vmap(lo, hi):
    """vmap over two mean loads equals one-by-one runs.

    Batched and single runs are not bitwise equal (XLA's batched kernels round differently,
    ~1e-13 per period map at rtol 1e-10), and the continuation carries such differences
    along, up to the Newton tolerance. With the tight integrator and Newton at 1e-10 the
    points agree to 1e-10 and the special points (refined to 1e-9) to that tolerance.
    """
    loads = (0.3, 0.35)
    models = [reference_model(Fm=f) for f in loads]
    starts = [settled_state(m) for m in models]
    cont = settings(lo, hi, integrator=TIGHT_INTEGRATOR, newton_tol=1e-10)
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *models)
    b, sp = branches(stacked, jnp.stack(starts), cont)
    for k, (m, s) in enumerate(zip(models, starts, strict=True)):
        one = run_branch(m, s, cont)
        batched = as_numpy(*jax.tree.map(lambda x, k=k: x[k], (b, sp)))
        assert batched["n"] == one["n"]
        assert batched["result"] == one["result"]
        np.testing.assert_allclose(batched["u"], one["u"], rtol=0, atol=1e-10)
        np.testing.assert_array_equal(batched["stable"], one["stable"])
        np.testing.assert_array_equal(batched["sp_kind"], one["sp_kind"])
        np.testing.assert_array_equal(batched["sp_index"], one["sp_index"])
        np.testing.assert_allclose(batched["sp_u"][:, 2], one["sp_u"][:, 2], rtol=0, atol=1e-9)
        np.testing.assert_allclose(batched["sp_u"], one["sp_u"], rtol=0, atol=1e-8)
    return one


def test_vmap_over_parameter_sets_equals_one_by_one():
    """Window 0.2–0.7: grazing, the super-harmonic folds and the first period doublings."""
    last = check_vmap(0.2, 0.7)
    assert {FOLD, PERIOD_DOUBLING, GRAZING_LOSS} <= set(last["sp_kind"].tolist())


@pytest.mark.slow
def test_vmap_over_parameter_sets_whole_curve():
    check_vmap(*REF_RANGE)


@pytest.mark.parametrize(
    "shortcut", [{"chord_newton": True}, {"lazy_measures": True}], ids=["chord", "lazy"]
)
def test_evaluation_shortcuts_do_not_change_the_results(reference, shortcut):
    """The default run (plain Newton: a full evaluation at every iterate) finds the same
    special points as chord updates (the primal flow alone between full evaluations) and as
    lazy measures (orbit statistics only at iterates that may converge): λ to 1e-9, the state
    to 1e-7. Measured (chord runs against plain ones):
    λ ≤ 3e-10, the state ≤ 1.4e-8 (at folds, where a run with 100× tighter tolerances is
    itself 3.5e-8 away from either). The Newton paths, and so the step sizes and the points
    in between, differ slightly."""
    import dataclasses

    model = reference_model()
    cont = dataclasses.replace(settings(*REF_RANGE), **shortcut)
    b, sp = eqx.filter_jit(_branch)(model, _a(settled_state(model)), cont)  # its own compile
    other = as_numpy(b, sp)
    assert other["result"] == hj.RESULTS.successful and other["sp_converged"].all()
    np.testing.assert_array_equal(other["sp_kind"], reference["sp_kind"])
    np.testing.assert_allclose(other["sp_u"][:, 2], reference["sp_u"][:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(other["sp_u"], reference["sp_u"], rtol=0, atol=1e-7)
    assert other["n"] > 20 and abs(other["n"] - reference["n"]) <= 0.2 * reference["n"]
