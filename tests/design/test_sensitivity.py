"""Design sensitivity of the resonance peak (hypoid_jax.design._design over _sensitivity).

The exact gradients are checked against central finite differences of the whole pipeline:
for each step h the curve is re-computed from scratch at p ± h (a new start orbit, the
continuation, the refinement of the peak and of the fold), and steps h and h/2 are combined
by Richardson extrapolation. The finite-difference side reads the refined special points
only, never the sensitivity code.

Cost: every curve here uses the same static settings (capacity 400, as the notebook, whose
kernel then finds these compilations in the session's persistent cache) over a short ω̄
window that starts on the resonant branch (a start guess at the window's low end), so the
continuation compiles once and each curve takes a fraction of a second.
"""

import dataclasses
import io
import json
from contextlib import redirect_stdout

import equinox as eqx
import equinox._errors as eqx_errors
import jax
import numpy as np
import pytest
from helpers import central_difference

import hypoid_jax as hj
from hypoid_jax import cli
from hypoid_jax.cli import _main
from hypoid_jax.continuation._bifurcation import FOLD
from hypoid_jax.design._design import (
    SensitivityError,
    design_sensitivities,
    design_sensitivity,
    fold_gradients,
    select_peak,
)
from hypoid_jax.model._named_parameters import (
    named_gradient,
    named_values,
    parameter_names,
    with_named,
)

SETTINGS = {"capacity": 400}  # as notebooks/sensitivity.ipynb: its kernel reuses our compiles
REL = 1e-5  # asserted; the Richardson estimates agree to ~1e-7 or better

# Reference set: resonant branch from ω̄ = 0.65 (the stable double-sided orbit there) through
# the primary peak (ω̄* ≈ 0.799) and its fold (≈ 0.8025), back down the unstable branch.
REF_WINDOW, REF_START = (0.65, 0.9), [1.60503024, 1.53889754]
# Another set (lighter damping, higher load): peak ≈ 0.848, fold ≈ 0.851.
OTHER = {"zeta": 0.04, "mean_force": 1800.0}
OTHER_WINDOW, OTHER_START = (0.7, 0.95), [2.24418162, 1.6766798]


def curve(gear, window, start, **settings):
    return hj.frequency_response(
        gear, *window, continuation={**SETTINGS, **settings}, start=start, progress=False
    )


def resonance_fold(response, w_peak) -> float:
    """ω̄ of the fold that ends the resonant branch just above the peak."""
    sp, n = response.special, int(response.special.n)
    w = np.asarray(sp.u[:n, 2])
    folds = [wi for wi, k in zip(w, np.asarray(sp.kind[:n]), strict=True) if k == FOLD]
    above = [wi for wi in folds if wi > w_peak]
    assert above, f"no fold above the peak at {w_peak}: {folds}"
    return float(min(above))


def observables(gear, window, start) -> np.ndarray:
    """[peak amplitude (µm), peak ω̄, fold ω̄] from a fresh curve (no sensitivity code)."""
    response = curve(gear, window, start)
    sp = response.special
    k = select_peak(response)
    amplitude_um = float(gear.dte_um(sp.measures.amplitude[k]))
    w = float(sp.u[k, 2])
    return np.array([amplitude_um, w, resonance_fold(response, w)])


def exact(sens) -> dict[str, np.ndarray]:
    """name → [dA/dp (µm per unit), dω̄*/dp, dω̄_fold/dp] in named units."""
    fold_w = resonance_fold(sens.response, sens.w)
    (fold,) = [f for f in sens.folds if f.w == fold_w]
    g, gw, gf = sens.named_gradient, sens.named_w_gradient, fold.named_w_gradient
    return {k: np.array([g[k], gw[k], gf[k]]) for k in g}


def fd(gear, window, start, name, h) -> np.ndarray:
    v0 = named_values(gear)[name]
    f = lambda x: observables(with_named(gear, {name: x[0]}), window, start)  # noqa: E731
    return central_difference(f, [v0], h)[:, 0]


@pytest.fixture(scope="module")
def reference():
    gear = hj.reference_gear()
    return design_sensitivity(gear, response=curve(gear, REF_WINDOW, REF_START))


@pytest.fixture(scope="module")
def other():
    gear = with_named(hj.reference_gear(), OTHER)
    return design_sensitivity(gear, response=curve(gear, OTHER_WINDOW, OTHER_START))


@pytest.fixture(scope="module")
def no_peak():
    """Reference set from ω̄ = 0.55 (transient start): a period doubling and a fold of
    single-sided orbits, then off the window at 0.525; no amplitude maximum."""
    return curve(hj.reference_gear(), (0.55, 0.9), None)


@pytest.fixture(autouse=True)
def _keep_equinox_error_mode(monkeypatch):
    # The CLI sets EQX_ON_ERROR=nan unless it is set; keep the session's mode.
    monkeypatch.setenv("EQX_ON_ERROR", eqx_errors.EQX_ON_ERROR)


# -- gradients against finite differences of the whole pipeline -------------------------


def test_reference_peak_matches_the_known_values(reference):
    assert reference.amplitude_um == pytest.approx(71.3175, abs=1e-4)
    assert reference.w == pytest.approx(0.799218, abs=1e-6)
    assert reference.rpm == pytest.approx(float(reference.gear.pinion_rpm(reference.w)))
    assert reference.precision < 1e-9
    # The lead's check of _sensitivity (dA/db = −1.68856 µm/µm): same point, same numbers.
    assert reference.named_gradient["half_backlash_um"] == pytest.approx(-1.6885568, rel=1e-6)


# (name, step h in the named unit): about 1 % of the value.
REFERENCE_STEPS = [
    ("half_backlash_um", 0.2),
    ("zeta", 1e-3),
    ("mean_force", 15.0),
    ("ste_amplitude_1_um", 0.1),
]


@pytest.mark.parametrize("name, h", REFERENCE_STEPS)
def test_reference_gradients_match_finite_differences(reference, name, h):
    approx = fd(reference.gear, REF_WINDOW, REF_START, name, h)
    want = exact(reference)[name]
    err = np.abs(approx - want) / np.abs(want)
    assert np.all(err < REL), f"{name}: exact {want}, FD {approx}, rel err {err}"


@pytest.mark.parametrize("name, h", [("half_backlash_um", 0.2), ("zeta", 8e-4)])
def test_other_set_gradients_match_finite_differences(other, name, h):
    approx = fd(other.gear, OTHER_WINDOW, OTHER_START, name, h)
    want = exact(other)[name]
    err = np.abs(approx - want) / np.abs(want)
    assert np.all(err < REL), f"{name}: exact {want}, FD {approx}, rel err {err}"


def test_richardson_estimates_converge_to_the_gradient(reference):
    """Successive steps: the plain central difference errors fall as h², the extrapolated
    ones sit far below them (so the agreement above is not a lucky step size)."""
    want = exact(reference)["half_backlash_um"]
    hs = (0.4, 0.2, 0.1)
    plain = [
        central_difference(
            lambda x: observables(
                with_named(reference.gear, {"half_backlash_um": x[0]}), REF_WINDOW, REF_START
            ),
            [20.0],
            h,
            richardson=False,
        )[:, 0]
        for h in hs
    ]
    errs = [np.max(np.abs(p - want) / np.abs(want)) for p in plain]
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.1)
    assert errs[1] / errs[2] == pytest.approx(4.0, rel=0.1)
    richardson = [(4 * plain[i + 1] - plain[i]) / 3 for i in range(2)]
    assert max(np.max(np.abs(r - want) / np.abs(want)) for r in richardson) < 0.02 * errs[2]


def test_single_sided_fold_does_not_depend_on_backlash(no_peak):
    """Physics: without back-flank contact, y = δ − b removes b from the equation (F_m and
    e_n fixed in N and m), so a fold of a single-sided orbit has dω̄/db = 0 exactly."""
    response = no_peak
    sp = response.special
    n = int(sp.n)
    (fold,) = fold_gradients(response)
    i = [j for j in range(n) if int(sp.kind[j]) == FOLD][0]
    assert float(sp.measures.x_min[i]) > -1.0  # no back-flank contact at this fold
    assert fold.w == pytest.approx(0.64061, abs=1e-5)
    assert abs(fold.named_w_gradient["half_backlash_um"]) < 1e-9
    assert abs(fold.named_w_gradient["zeta"]) > 1e-3  # it does depend on the damping


# -- the peak is a true extremum, and stays put --------------------------------------------


def test_peak_is_the_maximum_of_a_dense_branch_sampling(reference):
    """A densely sampled stretch of the branch (ω̄ spacing ≈ 5e-5; no refinement used): no
    sample exceeds the refined peak, and polynomials through the top samples are stationary
    at the refined ω̄* with the refined amplitude."""
    k, w_star = reference.peak_index, reference.w
    a_star = float(reference.response.special.measures.amplitude[k])
    branch = reference.response.branch
    # start on the way up to the peak (the branch comes back down below it after the fold)
    rows = int(reference.response.special.index[k])
    i = int(np.argmin(np.abs(np.asarray(branch.u[:rows, 2]) - (w_star - 1e-3))))
    dense = curve(
        reference.gear,
        (float(branch.u[i, 2]), w_star + 8e-4),  # below the fold (ω̄ ≈ 0.8025)
        np.asarray(branch.u[i, :2]),
        ds=3e-3,
        ds_max=3e-3,
    )
    assert dense.ok
    m = dense.n_points
    w = np.asarray(dense.branch.u[:m, 2])
    amp = np.asarray(dense.branch.measures.amplitude[:m])
    assert np.all(np.diff(w) > 0) and np.max(np.diff(w)) < 1e-4 and m > 20
    assert amp.max() <= a_star * (1 + 1e-11)
    top3, top5 = np.argsort(-amp)[:3], np.argsort(-amp)[:5]
    c2, c1, _ = np.polyfit(w[top3] - w_star, amp[top3], 2)
    assert c2 < 0 and abs(c1 / (2 * c2)) < 1e-6  # parabola vertex
    cubic = np.poly1d(np.polyfit(w[top5] - w_star, amp[top5], 3))
    (root,) = [r.real for r in cubic.deriv().roots if abs(r) < 1e-4]
    assert abs(root) < 2e-8
    assert cubic(root) == pytest.approx(a_star, rel=1e-9)  # Newton/ODE noise ~1e-10


def test_peak_does_not_move_when_tolerances_tighten(reference):
    """Newton and refinement tolerances 100× tighter: the same peak."""
    gear = reference.gear
    tight = design_sensitivity(
        gear,
        response=curve(gear, REF_WINDOW, REF_START, rtol=1e-11, atol=1e-11, refine_tol=1e-11),
    )
    assert tight.w == pytest.approx(reference.w, abs=1e-9)
    assert tight.amplitude_um == pytest.approx(reference.amplitude_um, rel=1e-9)
    g, gt = reference.named_gradient, tight.named_gradient
    for k in ("half_backlash_um", "zeta", "mean_force"):
        assert gt[k] == pytest.approx(g[k], rel=1e-7)


@pytest.mark.slow
def test_peak_does_not_move_when_the_integrator_tightens(reference):
    """ODE tolerances 100× tighter (a separate compilation, hence slow)."""
    gear = reference.gear
    integrator = hj.Integrator(rtol=1e-12, atol=1e-14)
    tight = design_sensitivity(
        gear, response=curve(gear, REF_WINDOW, REF_START, integrator=integrator)
    )
    assert tight.w == pytest.approx(reference.w, abs=1e-8)
    assert tight.amplitude_um == pytest.approx(reference.amplitude_um, rel=1e-8)
    assert tight.named_gradient["half_backlash_um"] == pytest.approx(
        reference.named_gradient["half_backlash_um"], rel=1e-6
    )


# -- batches -------------------------------------------------------------------------------


@pytest.mark.slow  # its own compilation of the batched second-order solve (~25-50 s)
def test_vmapped_gradients_equal_one_by_one(reference):
    gears = [reference.gear, with_named(reference.gear, {"half_backlash_um": 19.0})]
    batch = design_sensitivities(
        gears, None, REF_WINDOW, SETTINGS, start=[REF_START, REF_START], folds=False
    )
    stacked = jax.tree.map(lambda *x: np.stack(x), *gears)
    again = design_sensitivities(
        stacked, None, REF_WINDOW, SETTINGS, start=[REF_START, REF_START], folds=False
    )
    for b, a, gear in zip(batch, again, gears, strict=True):
        one = design_sensitivity(gear, response=b.response, folds=False)
        # Batched integrations may take other adaptive steps (round-off in the error
        # estimates, FMA contraction): agreement near the ODE tolerance, not bit for bit.
        assert b.amplitude_um == pytest.approx(one.amplitude_um, rel=1e-9)
        assert b.w == one.w
        for tree in ("gradient", "w_gradient", "rpm_gradient"):
            x, y, z = (
                np.concatenate([np.ravel(v) for v in jax.tree.leaves(getattr(s, tree))])
                for s in (b, a, one)
            )
            np.testing.assert_allclose(x, z, rtol=1e-6, atol=1e-9 * np.max(np.abs(z)))
            np.testing.assert_array_equal(x, y)
    assert batch[1].amplitude_um != batch[0].amplitude_um


# -- selection, labels, checks -------------------------------------------------------------


def test_selection_picks_largest_or_nearest_and_checks_convergence(reference, no_peak):
    response = reference.response
    k = select_peak(response)
    assert select_peak(response, near=0.7) == k  # the only peak in the window
    special = eqx.tree_at(
        lambda s: s.converged, response.special, response.special.converged.at[k].set(False)
    )
    bad = dataclasses.replace(response, special=special)
    with pytest.raises(SensitivityError, match="did not converge"):
        select_peak(bad)
    with pytest.raises(SensitivityError, match="no resonance peak"):
        design_sensitivity(reference.gear, response=no_peak)
    with pytest.raises(ValueError, match="other parameters"):
        design_sensitivity(with_named(reference.gear, {"zeta": 0.06}), response=response)


def test_fold_results_and_json_record(reference):
    (fold,) = [f for f in reference.folds if abs(f.w - 0.8025) < 1e-3]
    assert fold.precision < 1e-9
    assert fold.rpm == pytest.approx(float(reference.gear.pinion_rpm(fold.w)))
    rec = json.loads(json.dumps(reference.to_json(), allow_nan=False))
    for key in (
        "peak_amplitude_um",
        "peak_w",
        "peak_rpm",
        "gradient",
        "peak_w_gradient",
        "peak_rpm_gradient",
        "fold_gradients",
    ):
        assert key in rec
    assert rec["gradient"]["half_backlash_um"] == reference.named_gradient["half_backlash_um"]
    assert {f["w"] for f in rec["fold_gradients"]} == {f.w for f in reference.folds}
    assert "half_backlash_um" in reference.summary()


# -- the named view ------------------------------------------------------------------------


def test_named_view_units_and_round_trip():
    gear = hj.reference_gear()
    names = parameter_names(gear)
    assert names[:4] == [
        "mass",
        "mesh_stiffness",
        "stiffness_ratio_1",
        "stiffness_phase_1",
    ]
    assert "ste_amplitude_2_um" in names and "half_backlash_um" in names
    values = named_values(gear)
    assert values["half_backlash_um"] == pytest.approx(20.0)
    assert values["ste_amplitude_1_um"] == pytest.approx(10.0)
    assert values["mean_force"] == pytest.approx(1500.0)
    changed = with_named(gear, {"half_backlash_um": 25.0, "ste_phase_2": 0.5})
    assert float(changed.half_backlash) == pytest.approx(25e-6)
    assert float(changed.ste_phase[1]) == 0.5 and float(changed.ste_phase[0]) == 0.0
    assert named_values(with_named(gear, values)) == pytest.approx(values)
    # A gradient per metre is a gradient per µm times 1e6.
    grad = jax.tree.map(lambda x: np.ones_like(np.asarray(x)), gear)
    g = named_gradient(grad)
    assert g["half_backlash_um"] == pytest.approx(1e-6) and g["mean_force"] == 1.0
    with pytest.raises(ValueError, match="unknown parameter"):
        with_named(gear, {"backlash": 1.0})
    with pytest.raises(ValueError, match="half_backlash"):
        with_named(gear, {"half_backlash_um": -1.0})
    # With a known pinion base radius the load has a second name, as a torque.
    geared = hj.gear_parameters(**{**REFERENCE_ARGS, "pinion_base_radius": 0.02})
    assert "pinion_torque" not in names and named_values(geared)["pinion_torque"] == 30.0
    assert float(with_named(geared, {"pinion_torque": 36.0}).mean_force) == pytest.approx(1800.0)
    g = named_gradient(jax.tree.map(lambda x: np.ones_like(np.asarray(x)), geared))
    assert g["pinion_torque"] == pytest.approx(1.0 / 0.02)  # dA/dT = dA/dF_m / R_bp
    with pytest.raises(ValueError, match="not both"):
        with_named(geared, {"pinion_torque": 36.0, "mean_force": 1800.0})


REFERENCE_ARGS = dict(
    mass=0.05, mesh_stiffness=2.5e8, stiffness_harmonics=[[0.2, 0.0]],
    ste_harmonics=[[10e-6, 0.0], [2e-6, 0.0]], half_backlash=20e-6, zeta=0.05,
    pinion_teeth=11, gear_teeth=41, mean_force=1500.0,
)  # fmt: skip


# -- the command line ----------------------------------------------------------------------


def run_cli(argv):
    out = io.StringIO()
    with redirect_stdout(out):
        code = cli.main(argv)
    return code, out.getvalue()


def run_command(argv):
    """The command as cli.main runs it, without main's switching of JAX's persistent cache:
    with the session's cache on (tests/conftest.py), flipping it changes JAX's in-memory cache
    keys, and everything already compiled in this process would compile again."""
    args = _main._parser().parse_args(argv)
    out = io.StringIO()
    with redirect_stdout(out):
        code = args.run(args)
    return code, out.getvalue()


@pytest.fixture
def restore_jax_cache():
    old = (jax.config.jax_enable_compilation_cache, jax.config.jax_compilation_cache_dir)
    yield
    jax.config.update("jax_enable_compilation_cache", old[0])
    jax.config.update("jax_compilation_cache_dir", old[1])


def test_cli_prints_the_peak_and_its_gradients(reference, tmp_path):
    config = tmp_path / "gear.toml"
    config.write_text(
        '[gear]\nbase = "reference"\n\n[continuation]\ncapacity = 400\nw_min = 0.65\nw_max = 0.9\n'
    )
    code, out = run_command(["sensitivity", "--config", str(config), "--no-progress"])
    assert code == 0
    rec = json.loads(out)
    assert rec["result"] == "successful"
    assert rec["peak_amplitude_um"] == pytest.approx(reference.amplitude_um, rel=1e-9)
    assert rec["peak_w"] == pytest.approx(reference.w, abs=1e-9)
    assert rec["peak_rpm"] == pytest.approx(reference.rpm, rel=1e-9)
    assert set(rec["gradient"]) == set(parameter_names(reference.gear))
    for key in ("gradient", "peak_w_gradient", "peak_rpm_gradient"):
        assert rec[key]["half_backlash_um"] == pytest.approx(
            reference.to_json()[key]["half_backlash_um"], rel=1e-6
        )
    folds = rec["fold_gradients"]
    assert folds and {"w", "rpm", "w_gradient", "rpm_gradient"} <= set(folds[0])


def test_cli_model_config_is_a_one_line_error(tmp_path, capsys, restore_jax_cache):
    config = tmp_path / "model.toml"
    config.write_text("[model]\nzeta = 0.05\nFm = 0.3\n")
    code, out = run_cli(["sensitivity", "--config", str(config), "--near", "0.8", "--no-cache"])
    err = capsys.readouterr().err
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "[gear]" in err


# -- the design helper ---------------------------------------------------------------------


def test_minimize_peak_moves_downhill_to_the_active_bound(reference):
    """On [19, 21] µm the primary peak falls monotonically with b (dA/db < 0): the bounded
    optimiser must end at the upper bound, lower than where it started."""
    design = hj.minimize_peak(
        reference.gear,
        {"half_backlash_um": (19.0, 21.0)},
        w_range=REF_WINDOW,
        continuation=SETTINGS,
        start=REF_START,
        maxiter=5,
    )
    assert design.at_bound == {"half_backlash_um": "upper"}
    assert design.values["half_backlash_um"] == pytest.approx(21.0)
    assert (
        design.amplitude_um
        < design.initial_amplitude_um
        == pytest.approx(reference.amplitude_um, rel=1e-9)
    )
    assert float(design.gear.half_backlash) == pytest.approx(21e-6)
    assert design.history[0]["gradient"]["half_backlash_um"] == pytest.approx(
        reference.named_gradient["half_backlash_um"], rel=1e-9
    )
    with pytest.raises(ValueError, match="unknown parameter"):
        hj.minimize_peak(reference.gear, {"backlash": (1.0, 2.0)})
