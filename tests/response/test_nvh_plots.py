"""NVH plots: the run-up / run-down paths follow the sweep rule's legs and jumps, the order
map holds the orbits' harmonics in µm along the path, overlays label every design, the
files the CLI writes with --nvh. Over ω̄ 0.3–0.9 of the reference set: three folds, jumps
both ways and a period-2 stretch (the up-sweep off the branch)."""

import dataclasses

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import hypoid_jax as hj
from hypoid_jax.response import order_map, sweep_legs

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def response():
    return hj.frequency_response(hj.reference_gear(), 0.3, 0.9, progress=False)


@pytest.mark.parametrize("sweep", ["up", "down"])
def test_sweep_legs_cover_the_range_and_jump_where_the_rule_says(response, sweep):
    h = response.hysteresis()
    legs = sweep_legs(response, sweep, "amplitude")
    path = h.path_up if sweep == "up" else h.path_down
    assert len(legs) == len(path)
    lo, hi = response.bounds
    spans = [(p[2], p[3]) for p in path]
    if sweep == "down":
        spans = spans[::-1]
    assert spans[0][0] == pytest.approx(lo) and spans[-1][1] == pytest.approx(hi)
    for (_, b), (a, _) in zip(spans[:-1], spans[1:], strict=True):
        assert a == pytest.approx(b, abs=1e-12)  # legs meet: a jump, not a gap
    on = [leg for leg in legs if leg is not None]
    assert all(np.all(np.diff(ws) >= 0) for ws, _ in on)
    jumps = h.jump_up if sweep == "up" else h.jump_down
    landing = [j for j in jumps if j.amplitude_to is not None]
    assert landing
    for j in landing:  # the leg before the jump ends at amplitude_from, the next starts at _to
        ends = [(ws, vs) for ws, vs in on if np.isclose(ws[0], j.w) or np.isclose(ws[-1], j.w)]
        values = {
            round(float(v), 9)
            for ws, vs in ends
            for w, v in ((ws[0], vs[0]), (ws[-1], vs[-1]))
            if np.isclose(w, j.w)
        }  # noqa: E501
        assert round(j.amplitude_from, 9) in values and round(j.amplitude_to, 9) in values
    off = h.off_branch_up if sweep == "up" else h.off_branch_down
    assert sum(leg is None for leg in legs) == len(off)


def test_order_map_is_the_branch_harmonics_in_um_along_the_run_up(response):
    rpm, ks, values = order_map(response, "up", n=400)
    assert list(ks) == list(range(1, 8)) and values.shape == (7, 400)
    gear = response.gear
    um = float(gear.half_backlash) * 1e6
    df = response.to_dataframe()
    h = response.hysteresis()
    w = rpm / float(gear.pinion_rpm(1.0))
    for a, b in h.off_branch_up:
        assert np.all(np.isnan(values[:, (w > a + 1e-9) & (w < b - 1e-9)]))
    first, last, lo, hi = h.path_up[0]
    run = df.iloc[first : last + 1]
    inside = (w > run["w"].min()) & (w < min(hi, run["w"].max()))
    expected = np.interp(w[inside], run["w"], run["h1"]) * um
    np.testing.assert_allclose(values[0, inside], expected, rtol=1e-12)
    assert np.nanmax(values[0]) > 10 * np.nanmax(values[6])  # the mesh order dominates


def test_nvh_figure_and_order_map_are_drawn_with_titles(response):
    fig = response.plot_nvh(fig=Figure())
    axes = fig.get_axes()
    assert len(axes) == 3
    assert [ax.get_ylabel() for ax in axes] == [
        "DTE peak-to-peak (µm)",
        "dynamic factor F_max / F_m",
        "max mesh force (N)",
    ]
    assert "F_m = 1500 N" in fig._suptitle.get_text()
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert labels[:2] == ["run-up", "run-down"]
    assert all(len(ax.lines) > 10 for ax in axes)
    ax = response.plot_order_map(ax=Figure().add_subplot())
    assert ax.get_title().startswith("run-up: F_m = 1500 N") and ax.collections


def test_several_designs_on_one_axes_with_labels(response):
    wide = dataclasses.replace(hj.reference_gear(), half_backlash=np.asarray(30e-6))
    other = hj.frequency_response(wide, 0.3, 0.9, progress=False)
    ax = hj.plot_frc(
        [response, other], ax=Figure().add_subplot(), y="dte_pp_um", x="rpm",
        labels=["b = 20 µm", "b = 30 µm"], colors=["C0", "C3"],
    )  # fmt: skip
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts[:3] == ["b = 20 µm", "b = 30 µm", "unstable"]
    assert ax.get_xlabel() == "pinion speed (rpm)"
    lo, hi = (float(hj.reference_gear().pinion_rpm(w)) for w in (0.3, 0.9))
    assert ax.get_xlim()[0] < lo < ax.get_xlim()[0] + 0.02 * (hi - lo)
    with pytest.raises(ValueError, match="one entry per curve"):
        hj.plot_frc([response, other], labels=["only one"])
    model_only = hj.frequency_response(hj.reference_gear().to_model(0.3), 0.3, 0.4,
                                       progress=False)  # fmt: skip
    with pytest.raises(ValueError, match="x='rpm' needs a physical gear set"):
        model_only.plot(x="rpm")
