"""Loci of the operating map against independent truths: separate one-parameter curves, a
cusp's scaling laws, the damped Hill equation's tongue (SciPy), the closed-form linear
grazing, and the fold gradients of the design wing.

Every map here has a GearParameters base of the reference set's shapes, so that the two
compiled correctors (fold/flip, grazing) serve them all."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import hypoid_jax as hj
from hypoid_jax.operating_map import MapError, operating_map
from hypoid_jax.study import StudyError, apply, parse_parameter

GEAR = hj.reference_gear()
K0, B = float(GEAR.mesh_stiffness), float(GEAR.half_backlash)
SMOOTH = ("fold", "period_doubling", "grazing")


def _gear(**changes):
    return dataclasses.replace(GEAR, **changes)


def _smooth_special_points(response):
    return [
        (row["type"], row["surface"], row["w"])
        for row in response.special_points_table()
        if row["type"] in SMOOTH
        and row["certified"]
        and not row["grazing_induced"]
        # (a grazing at an interior extremum of X has no locus: x_min's defining system
        # does not hold it)
        and not row["interior"]
    ]


@pytest.fixture(scope="module")
def reference_map():
    return operating_map(GEAR, "Fm", (0.05, 0.8), seeds=4, progress=False)


@pytest.mark.parametrize("p_k", [0.15, 0.5, 0.7])
def test_loci_cross_where_one_parameter_curves_have_their_special_points(reference_map, p_k):
    """Both ways: every smooth special point of a separate curve at p_k lies on a locus,
    and every locus crossing of p_k is one of them, to 1e-7 in ω̄ (0.5 and 0.7 hold
    grazings whose loci do not reach the base value 0.3: the seed curves find them; 4 seeds,
    at 0.144, 0.331, 0.519 and 0.706, are enough at these three loads)."""
    param = parse_parameter("Fm", GEAR)
    curve = hj.frequency_response(apply(GEAR, {param: p_k}), 0.2, 2.0, progress=False)
    points = _smooth_special_points(curve)
    crossings = [
        (locus.type, locus.surface, w) for locus in reference_map.loci for w in locus.solve_at(p_k)
    ]
    assert len(points) >= 6
    for kind, surface, w in points:
        near = [abs(w - v) for k, s, v in crossings if (k, s) == (kind, surface)]
        assert near and min(near) < 1e-7, (kind, surface, w)
    for kind, surface, w in crossings:
        near = [abs(w - v) for k, s, v in points if (k, s) == (kind, surface)]
        assert near and min(near) < 1e-7, (kind, surface, w)


def test_a_cusp_is_where_a_pair_of_folds_coalesces(reference_map):
    """Below the cusp the one-parameter curves have two folds near it, above none; the
    two fold orbits' amplitudes differ like √ε and their frequencies like ε^(3/2)."""
    cusps = [p for p in reference_map.codim2_points() if p["type"] == "cusp"]
    cusp = max(cusps, key=lambda c: c["p"])  # the one at F̄m ≈ 0.674, ω̄ ≈ 0.700
    param = parse_parameter("Fm", GEAR)

    def folds_near(p):
        curve = hj.frequency_response(apply(GEAR, {param: p}), 0.2, 2.0, progress=False)
        rows = curve.special_points_table()
        return [
            (r["w"], r["amplitude"])
            for r in rows
            if r["type"] == "fold" and abs(r["w"] - cusp["w"]) < 0.01
        ]

    eps = np.array([4e-3, 1e-3, 2.5e-4])
    gaps = []
    for e in eps:
        pair = folds_near(cusp["p"] - e)
        assert len(pair) == 2, pair
        gaps.append((abs(pair[0][0] - pair[1][0]), abs(pair[0][1] - pair[1][1])))
        assert folds_near(cusp["p"] + e) == []
    gaps = np.array(gaps)
    slope_w = np.polyfit(np.log(eps), np.log(gaps[:, 0]), 1)[0]
    slope_a = np.polyfit(np.log(eps), np.log(gaps[:, 1]), 1)[0]
    assert abs(slope_a - 0.5) < 0.05 and abs(slope_w - 1.5) < 0.1, (slope_a, slope_w)


def _hill_monodromy(w, a, zeta):
    def rhs(tau, y):
        k = 1.0 + a * np.cos(w * tau)
        return [y[1], -2 * zeta * y[1] - k * y[0], y[3], -2 * zeta * y[3] - k * y[2]]

    sol = solve_ivp(rhs, (0, 2 * np.pi / w), [1, 0, 0, 1], method="DOP853", rtol=1e-12, atol=1e-14)
    y = sol.y[:, -1]
    return np.array([[y[0], y[2]], [y[1], y[3]]])


def test_period_doubling_locus_is_the_damped_hill_tongue():
    """With a large mean load (never any contact loss) and no STE the orbit's stability is
    that of Y'' + 2ζY' + κ(τ)Y = 0: its period-doubling locus in (ω̄, a_1) is the
    principal tongue, whose edges SciPy finds as roots of det(M + I) = 0."""
    zeta, fm = 0.02, 20.0
    gear = _gear(
        zeta=zeta, mean_force=fm * K0 * B, stiffness_ratio=[0.25], ste_amplitude=[0.0, 0.0]
    )
    omap = operating_map(
        gear,
        "stiffness_amp_1",
        (0.03, 0.4),
        (1.6, 2.4),
        types=("period_doubling",),
        seeds=0,
        progress=False,
    )
    assert len(omap.loci) == 1  # both edges at the base value lie on one tongue
    tongue = omap.loci[0]

    def flip(w, a):
        return np.linalg.det(_hill_monodromy(w, a, zeta) + np.eye(2))

    for a in (0.15, 0.3, 0.38):
        mine = tongue.solve_at(a)
        assert len(mine) == 2
        for w in mine:
            edge = brentq(flip, w - 2e-3, w + 2e-3, args=(a,), xtol=1e-13)
            assert abs(w - edge) < 1e-7, (a, w, edge)
    (tip,) = [e for e in tongue.events if e.type == "p_extremum"]
    assert abs(flip(tip.w, tip.p)) < 1e-8  # the tip is on the tongue, where its edges meet
    assert flip(tip.w, tip.p - 1e-3) * flip(tip.w, tip.p + 1e-3) < 0


def test_contact_loss_grazing_locus_is_the_closed_form_linear_one():
    """κ ≡ 1 and X > 1: the orbit is linear, X = 1 + F̄m + A(ω̄) cos(θ + φ) with
    A = ω̄² ē / |1 − ω̄² + 2iζω̄|, so contact loss starts exactly where A = F̄m."""
    e_bar, zeta = 0.5, 0.05
    gear = _gear(
        stiffness_ratio=[0.0], ste_amplitude=[e_bar * B, 0.0], zeta=zeta, mean_force=0.6 * K0 * B
    )
    omap = operating_map(
        gear, "Fm", (0.3, 1.5), (0.2, 3.0), types=("grazing",), seeds=0, progress=False
    )
    loss = [locus for locus in omap.loci if locus.surface == "contact_loss"]
    assert len(loss) == 2  # below and above the resonance
    for locus in loss:
        w = locus.w
        amplitude = w**2 * e_bar / np.abs(1 - w**2 + 2j * zeta * w)
        assert len(w) > 5 and np.max(np.abs(locus.p - amplitude)) < 1e-8


def test_fold_locus_slopes_are_the_fold_gradients():
    """dω̄/dF_m along each fold locus, at the base load, equals the implicit-function
    gradient of that fold's frequency (design.fold_gradients) to 1e-6."""
    omap = operating_map(
        GEAR, "mean_force", (1000.0, 2000.0), types=("fold",), seeds=0, progress=False
    )
    base = omap.base_value
    folds = hj.fold_gradients(omap.response)
    assert len(folds) >= 5
    for fold in folds:
        expected = float(fold.w_gradient.mean_force)
        slopes = [
            float(locus.slope[i])
            for locus in omap.loci
            for i in np.flatnonzero((locus.p == base) & (np.abs(locus.w - fold.w) < 1e-8))
        ]
        assert len(slopes) == 1, fold.w
        assert abs(slopes[0] - expected) <= 1e-6 * abs(expected), (fold.w, slopes, expected)


def test_map_tables_and_files(reference_map, tmp_path):
    frame = reference_map.to_dataframe()
    for column in (
        "locus",
        "type",
        "surface",
        "period",
        "w",
        "p",
        "Fm",
        "rpm",
        "amplitude",
        "mu1_re",
        "mu2_im",
    ):
        assert column in frame
    assert set(frame["type"]) == set(SMOOTH)
    assert frame["p"].between(0.05 - 1e-12, 0.8 + 1e-12).all()
    assert frame["w"].between(0.2 - 1e-12, 2.0 + 1e-12).all()
    fold_mu = frame[frame["type"] == "fold"][["mu1_re", "mu1_im"]].to_numpy()
    assert np.allclose(fold_mu, [1.0, 0.0], atol=1e-6)  # a multiplier at +1 all along
    flip_mu = frame[frame["type"] == "period_doubling"]
    assert np.allclose(
        np.minimum(abs(flip_mu["mu1_re"] + 1), abs(flip_mu["mu2_re"] + 1)), 0, atol=1e-6
    )
    out = reference_map.save(tmp_path / "map")
    assert {p.name for p in out.iterdir()} == {"loci.csv", "codim2.json", "map.png"}
    assert "cusp" in reference_map.summary()


def test_bad_arguments_are_refused_before_computing():
    with pytest.raises(StudyError, match="unknown parameter"):
        operating_map(GEAR, "Fmm", (0.1, 0.5))
    with pytest.raises(MapError, match="outside p_range"):
        operating_map(GEAR, "Fm", (0.4, 0.5))
    with pytest.raises(MapError, match="min < max"):
        operating_map(GEAR, "Fm", (0.5, 0.1))
    with pytest.raises(StudyError, match="no valid parameter set"):
        operating_map(GEAR, "zeta", (-0.1, 0.2))
    study = hj.Study(base=GEAR, parameters={"Fm": [0.2, 0.4]})  # its base set is the map's
    with pytest.raises(MapError, match="base value Fm = 0.3 lies outside"):
        operating_map(study, "Fm", (0.4, 0.5))


def _scipy_flip_coefficient(model, s, eps=1e-3):
    """c = ⟨p, C(q,q,q)⟩/6 − ⟨p, B(q, (Φ−I)⁻¹B(q,q))⟩/2 from the SciPy code: Φ from its
    variational equations, B and C by central differences of Φ (error ~ε²)."""
    from hypoid_jax import reference as ref

    params = ref.params_of(model)
    phi = ref.monodromy(params, s)
    values, vectors = np.linalg.eig(phi)
    q = np.real(vectors[:, np.argmin(abs(values + 1))])
    values, vectors = np.linalg.eig(phi.T)
    p = np.real(vectors[:, np.argmin(abs(values + 1))])
    p = p / (p @ q)

    def dphi(direction):  # ∂Φ/∂s · direction
        return (
            ref.monodromy(params, s + eps * direction) - ref.monodromy(params, s - eps * direction)
        ) / (2 * eps)

    b_qq = dphi(q) @ q
    r = np.linalg.solve(phi - np.eye(2), b_qq)
    c_qqq = (
        (ref.monodromy(params, s + eps * q) - 2 * phi + ref.monodromy(params, s - eps * q))
        / eps**2
        @ q
    )
    return p @ c_qqq / 6 - p @ (dphi(r) @ q) / 2


def test_flip_coefficients_and_generalized_period_doublings(reference_map):
    """The cubic coefficient of each doubling's normal form equals central differences of
    the SciPy code's Φ (to 1e-3 relative); where it changes sign along a locus (a
    generalized period doubling) the SciPy coefficient changes sign too."""
    param = parse_parameter("Fm", GEAR)

    def scipy_c(locus, i):
        model = apply(GEAR, {param: float(locus.p[i])}).to_model(float(locus.w[i]))
        return _scipy_flip_coefficient(model, locus.state[i])

    flips = [locus for locus in reference_map.loci if locus.type == "period_doubling"]
    at_base = [(l, i) for l in flips for i in np.flatnonzero(l.p == reference_map.base_value)]
    assert len(at_base) >= 2  # the start of each flip locus (4 doublings on 2 loci)
    for locus, i in at_base:
        c = locus.flip_coefficient[i]
        assert abs(c - scipy_c(locus, i)) <= 1e-3 * abs(c), (locus.w[i], c)
    gpd = [p for p in reference_map.codim2_points() if p["type"] == "generalized_period_doubling"]
    assert gpd
    for point in gpd:
        (locus,) = [l for l in flips if l.id == point["loci"][0]]
        c = locus.flip_coefficient
        k = int(np.argmin(np.hypot(locus.w - point["w"], locus.p - point["p"])))
        sides = [j for j in (k - 1, k, k + 1) if 0 <= j < len(c)]
        pairs = zip(sides, sides[1:], strict=False)
        change = [(a, b) for a, b in pairs if np.sign(c[a]) != np.sign(c[b])]
        assert change, point
        a, b = change[0]
        assert np.sign(scipy_c(locus, a)) == np.sign(c[a]) != np.sign(scipy_c(locus, b))


def test_shading_follows_the_sweep_rule_of_each_row():
    """Each shaded row is its curve's sweep rule: the hysteresis bands of the curve at that
    load are coded 'coexisting', its off-branch stretches 'period 2 or higher'."""
    from hypoid_jax.operating_map._regions import HYSTERESIS, PERIOD_2_PLUS

    omap = operating_map(
        GEAR, "Fm", (0.25, 0.35), types=("fold",), seeds=0, shade=3, progress=False
    )
    regions = omap.regions
    assert regions.code.shape == (3, 400) and np.all(regions.code >= 0)
    param = parse_parameter("Fm", GEAR)
    for row, p_value in enumerate(regions.p):
        h = hj.frequency_response(
            apply(GEAR, {param: float(p_value)}), 0.2, 2.0, progress=False
        ).hysteresis()
        for lo, hi in h.bands:
            inside = (regions.w > lo) & (regions.w < hi)
            assert np.all(np.isin(regions.code[row, inside], (HYSTERESIS, PERIOD_2_PLUS)))
        for lo, hi in [*h.off_branch_up, *h.off_branch_down]:
            inside = (regions.w > lo) & (regions.w < hi)
            assert np.all(regions.code[row, inside] == PERIOD_2_PLUS)
        assert np.any(regions.code[row] == HYSTERESIS)
