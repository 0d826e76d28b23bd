"""Special points of a reference branch: folds and stability changes, refined along the
arclength by regula falsi."""

from __future__ import annotations

import dataclasses

import numpy as np

from ._continuation import BranchPoint, augmented, branch_point, correct, tangent
from ._model import Params


# -- special points: folds and stability changes, refined along the arclength ---------------
@dataclasses.dataclass
class SpecialPoint:
    """A refined fold or stability change of a branch.

    Attributes:
        kind: "fold" (the ω̄ component of the tangent changes sign: the branch turns) or
            "stability_change" (max |μ| − 1 changes sign off a fold: a real multiplier
            through −1, a period doubling, or through +1 off a fold, a branch point; never a
            complex pair in this 2-D model, since μ1 μ2 = exp(−2ζT) < 1).
        w: ω̄ of the refined orbit (the last converged trial, or the bracket's right end b if
            none converged; then converged is False).
        s: its initial state [X, X'] at τ = 0.
        amplitude: (max X − min X)/2 over it.
        multipliers: its Floquet multipliers sorted by decreasing modulus.
        tangent: the branch's unit tangent there (oriented along the bracket's left point's).
        test_value: the test function there (tangent[2] for a fold, max |μ| − 1 otherwise).
        index: the bracket is branch[index − 1], branch[index].
        converged: every Newton corrector converged and the last ω̄ step is ≤ w_tol.
        iterations: regula-falsi trials (each a corrected orbit).
    """

    kind: str
    w: float
    s: np.ndarray
    amplitude: float
    multipliers: np.ndarray
    tangent: np.ndarray
    test_value: float
    index: int
    converged: bool
    iterations: int


def _fold_test(bp: BranchPoint) -> float:
    return float(bp.tangent[2])


def _stability_test(bp: BranchPoint) -> float:
    return float(np.max(np.abs(bp.multipliers))) - 1.0


def refine_special_points(
    p: Params,
    branch: list[BranchPoint],
    *,
    n_periods: int = 1,
    tol: float = 1e-10,
    w_tol: float = 1e-7,
    max_iter: int = 40,
    max_newton: int = 8,
    **kwargs,
) -> list[SpecialPoint]:
    """Every fold and stability change between consecutive points of a :func:`continuation`
    branch, located to |Δω̄| ≤ w_tol.

    A pair (a, b) brackets a fold where the ω̄ components of the tangents have opposite
    signs, and a stability change where max |μ| − 1 does; a stability change in a fold's
    bracket is the fold itself (a multiplier through +1) unless the unstable end's leading
    multiplier is negative, and is not reported twice. The crossing is parametrised by
    the arclength η along a's tangent t: each trial η is the orbit corrected from
    a.u + η t by the continuation's Newton ([G(u); t·(u − a.u − η t)] = 0, so b lies at
    η_b = t·(b.u − a.u)), and its test function (the ω̄ component of its tangent from the
    Jacobian, or max |μ| − 1) drives a modified regula falsi on [0, η_b] (Illinois'
    bracketing with the Anderson–Björck scaling of the retained end). It stops when ω̄
    moves by at most w_tol between successive trials (or the test value is exactly 0),
    and reports converged=False if a corrector fails or max_iter trials do not settle.

    Args:
        p: the parameters the branch was computed with (p.w is ignored).
        branch: the output of :func:`continuation` (with the same n_periods).
        tol, max_newton: Newton tolerance and step cap of the corrector.
        w_tol: tolerance on the ω̄ step between successive trials.
        max_iter: trial cap per special point.
        kwargs: passed to :func:`period_map` (rtol, atol, ...).

    Returns:
        The special points in branch order, a fold before a stability change in the
        same bracket.
    """
    out = []
    for i in range(1, len(branch)):
        a, b = branch[i - 1], branch[i]
        fold = _fold_test(a) * _fold_test(b) < 0
        unstable = a if _stability_test(a) > 0 else b
        stability = _stability_test(a) * _stability_test(b) < 0 and not (
            fold and unstable.multipliers[0].real > 0
        )
        kinds = [("fold", _fold_test)] if fold else []
        kinds += [("stability_change", _stability_test)] if stability else []
        for kind, test in kinds:
            args = (n_periods, tol, w_tol, max_iter, max_newton, kwargs)
            out.append(_refine(p, a, b, i, kind, test, *args))
    return out


def _refine(p, a, b, index, kind, test, n_periods, tol, w_tol, max_iter, max_newton, kwargs):
    """One special point of the bracket (a, b): Illinois / Anderson–Björck on η ∈ [0, η_b]."""
    tan, ua = a.tangent, a.u
    x0, f0 = 0.0, test(a)  # the retained end
    x1, f1 = float(tan @ (b.u - ua)), test(b)  # the latest iterate
    w_last, point, converged, it = None, b, False, 0
    while it < max_iter:
        it += 1
        x = (x0 * f1 - x1 * f0) / (f1 - f0)
        if not (min(x0, x1) < x < max(x0, x1)):
            x = 0.5 * (x0 + x1)
        u, _, ok = correct(p, ua + x * tan, tan, n_periods, tol, max_newton, kwargs)
        if not ok:
            break
        _, jac, fl = augmented(p, u, n_periods, kwargs)
        point = branch_point(u, fl, 0, tangent(jac, tan))
        fx = test(point)
        if fx == 0 or (w_last is not None and abs(point.w - w_last) <= w_tol):
            converged = True
            break
        w_last = point.w
        if np.sign(fx) == np.sign(f1):  # keep x0, scale its value (Anderson–Björck)
            m = 1.0 - fx / f1
            f0 *= m if m > 0 else 0.5
        else:
            x0, f0 = x1, f1
        x1, f1 = x, fx
    return SpecialPoint(
        kind=kind,
        w=point.w,
        s=point.s,
        amplitude=point.amplitude,
        multipliers=point.multipliers,
        tangent=point.tangent,
        test_value=test(point),
        index=index,
        converged=converged,
        iterations=it,
    )
