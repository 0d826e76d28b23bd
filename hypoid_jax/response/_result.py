"""The result of a frequency-response run: tables (physical units where known), hysteresis
jumps, a text summary, a plot and files. Only valid rows of the branch buffers are shown: a
point that did not converge is never reported as a solution."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

from ..continuation import (
    GRAZING_SURFACE,
    INTERIOR_GRAZINGS,
    KIND_NAMES,
    NEIMARK_SACKER,
    Branch,
    Certificates,
    Continuation,
    SpecialPoints,
    certify,
    torus_ratio,
)
from ..engine import N_HARMONICS, REGIME_NAMES, RESULTS, physical_measures
from ..model import GearParameters, Model, coordinate_names
from ._hysteresis import Hysteresis, hysteresis

COLUMNS = (
    "w",
    "rpm",
    "mesh_frequency_hz",
    "amplitude",
    "x_max",
    "x_min",
    "mean",
    "rms",
    "dte_pp_um",
    "max_mesh_force_N",
    "dynamic_factor",
    "max_dte_acceleration_m_s2",
    "stable",
    "regime",
    "mu1_re",
    "mu1_im",
    "mu2_re",
    "mu2_im",
    "abs_mu_max",
    "det_error",
    "newton_steps",
    *(f"h{k}" for k in range(N_HARMONICS)),
)
SPECIAL_KEYS = (
    "type",
    "surface",
    "interior",
    "w",
    "rpm",
    "amplitude",
    "dte_pp_um",
    "multipliers",
    "torus_ratio",
    "precision",
    "converged",
    "certified",
    "reason",
    "grazing_induced",
    "near_grazing",
    "residual",
    "branch_index",
)


def _np(x):
    return np.asarray(x)


_PHYSICAL = ("dte_pp_um", "max_mesh_force_N", "dynamic_factor", "max_dte_acceleration_m_s2")


@eqx.filter_jit
def _physical_columns(w, measures, gear) -> dict:
    """The gear's physical columns of every row of a buffer, in one compiled call (its
    shapes are the buffer's capacity: one program per capacity; done op by op, a fresh
    process loaded a dozen tiny programs from the cache, ~0.3 s)."""
    phys = physical_measures(measures, gear)
    columns = {"rpm": gear.pinion_rpm(w), "mesh_frequency_hz": gear.mesh_frequency_hz(w)}
    return columns | {name: phys[name] for name in _PHYSICAL}


def _point_columns(lam, measures, multipliers, model: Model, parameter: str, gear, n) -> dict:
    """Columns shared by branch points and special points: the first `n` rows of buffers
    (the arrays in full, as stored)."""
    full = _np(lam)
    w_full = full if parameter == "w" else np.full_like(full, float(model.w))
    physical = {}
    if gear is not None:
        physical = {k: _np(v)[:n] for k, v in _physical_columns(w_full, measures, gear).items()}
    measures, mu = _rows(measures, n), _np(multipliers)[:n]
    w = w_full[:n]
    cols = {} if parameter == "w" else {parameter: full[:n]}
    nan = np.full_like(w, np.nan)
    cols["w"] = w
    cols["rpm"] = physical.get("rpm", nan)
    cols["mesh_frequency_hz"] = physical.get("mesh_frequency_hz", nan)
    for name in ("amplitude", "x_max", "x_min", "mean", "rms"):
        cols[name] = _np(getattr(measures, name))
    for name in _PHYSICAL:
        cols[name] = physical.get(name, nan)
    cols["mu1_re"], cols["mu1_im"] = mu[:, 0].real, mu[:, 0].imag
    cols["mu2_re"], cols["mu2_im"] = mu[:, 1].real, mu[:, 1].imag
    cols["abs_mu_max"] = np.max(np.abs(mu), axis=1)
    harmonics = _np(measures.harmonics)
    for k in range(N_HARMONICS):
        cols[f"h{k}"] = harmonics[:, k]
    cols.update(_coordinate_columns(measures, model, gear))
    return cols


def _coordinate_columns(measures, model, gear) -> dict:
    """n degrees of freedom: each coordinate's extremes (units of b) and its structure
    (bearing) spring force's (units of k0 b); with a gear set also the peak-to-peak
    displacement in µm and the largest |force| in N (see Measures for their accuracy)."""
    cols = {}
    for i, name in enumerate(coordinate_names(model)):
        q_max, q_min = _np(measures.coordinate_max)[:, i], _np(measures.coordinate_min)[:, i]
        f_max = _np(measures.structure_force_max)[:, i]
        f_min = _np(measures.structure_force_min)[:, i]
        cols.update({f"{name}_max": q_max, f"{name}_min": q_min})
        cols.update({f"{name}_force_max": f_max, f"{name}_force_min": f_min})
        if gear is not None:
            cols[f"{name}_pp_um"] = _np(gear.dte_um(q_max - q_min))
            cols[f"{name}_force_max_N"] = _np(
                gear.force_n(np.maximum(np.abs(f_max), np.abs(f_min)))
            )
    return cols


def _rows(tree, n: int):
    return jax.tree.map(lambda a: _np(a)[:n], tree)


def json_ready(x):
    """Plain JSON values: NumPy scalars to Python ones, non-finite floats to None."""
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return _finite_or_none(x)
    return x


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


@dataclasses.dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A frequency-response curve: the branch, its special points, and views of them.

    Attributes:
        branch: the continued Branch (fixed-capacity buffers; rows ≥ branch.n are padding).
        special: the refined SpecialPoints.
        gear: the physical GearParameters, or None for a non-dimensional Model (then the
            physical columns are NaN and no rpm axis is drawn).
        continuation: the Continuation used (its bounds are the requested range).
        certificates: the special points' Certificates (None: computed from the branch on
            first use, without the re-examination `frequency_response` makes).
    """

    branch: Branch
    special: SpecialPoints
    gear: GearParameters | None
    continuation: Continuation
    certificates: Certificates | None = None

    @functools.cached_property
    def _certificates(self) -> Certificates:
        return (
            self.certificates
            if self.certificates is not None
            else certify(self.branch, self.special)
        )

    @property
    def special_certificates(self) -> Certificates:
        """The special points' Certificates (certified, reason, grazing_induced, ...)."""
        return self._certificates

    @property
    def all_certified(self) -> bool:
        """Every special point passed its certificate."""
        return bool(np.all(self._certificates.certified))

    # -- basic facts ------------------------------------------------------------------
    @property
    def parameter(self) -> str:
        return self.branch.parameter

    @property
    def bounds(self) -> tuple[float, float]:
        lo, hi = self.continuation.bounds
        return float(lo), float(hi)

    @property
    def n_points(self) -> int:
        return int(self.branch.n)

    @property
    def ok(self) -> bool:
        """The run went all the way to a bound of the range."""
        return bool(self.branch.result == RESULTS.successful)

    @property
    def result(self) -> str:
        return RESULTS[self.branch.result]

    @property
    def reached(self) -> float:
        n = self.n_points
        return float(self.branch.u[n - 1, -1]) if n else math.nan

    def __repr__(self) -> str:
        lo, hi = self.bounds
        return (
            f"FrequencyResponse({self.parameter} in [{lo:g}, {hi:g}], {self.n_points} points,"
            f" {int(self.special.n)} special points, result={self.result!r})"
        )

    # -- tables -----------------------------------------------------------------------
    def to_dataframe(self):
        """One row per valid (converged) branch point, in branch order.

        Columns: w (ω̄), rpm (pinion), mesh_frequency_hz, amplitude = (x_max − x_min)/2,
        x_max, x_min, mean, rms (of X = δ/b), dte_pp_um (µm), max_mesh_force_N (N),
        dynamic_factor (F_max/F_m), max_dte_acceleration_m_s2, stable, regime (name),
        mu1/mu2 (Floquet multipliers, decreasing modulus) as re/im, abs_mu_max, det_error
        (|det Φ − exp(−2ζnT)|), newton_steps, h0..h7 (|X| at harmonics k/n of the mesh
        frequency). Physical columns are NaN without a gear set; with a parameter other
        than ω̄ its values come first, in a column of its name. For n degrees of freedom,
        then for each coordinate (the bearing template's: torsion, pinion_bearing,
        gear_bearing): NAME_max, NAME_min (units of b), NAME_force_max, NAME_force_min (its
        structure spring force, units of k0 b), and with a gear set NAME_pp_um and
        NAME_force_max_N (largest |force|); from the solver's steps (Hermite-interpolated
        inside them), not located by Newton as X's extremes are.
        """
        return self._frame.copy()  # built once: the files and every plot read it

    @functools.cached_property
    def _frame(self):
        import pandas as pd

        b, n = self.branch, self.n_points
        cols = _point_columns(
            _np(b.u)[:, -1], b.measures, b.multipliers, b.model, self.parameter, self.gear, n
        )
        cols["stable"] = _np(b.stable)[:n].astype(bool)
        cols["regime"] = [REGIME_NAMES[int(r)] for r in _np(b.measures.regime)[:n]]
        cols["det_error"] = _np(b.det_error)[:n]
        cols["newton_steps"] = _np(b.newton_steps)[:n].astype(int)
        order = ([self.parameter] if self.parameter != "w" else []) + list(COLUMNS)
        order += [c for c in cols if c not in order]  # n degrees of freedom: coordinates
        return pd.DataFrame({c: cols[c] for c in order})

    def _special_columns(self) -> dict:
        """All point columns of the special points, plus type, surface, flags."""
        return dict(self._special_cols)

    @functools.cached_property
    def _special_cols(self) -> dict:
        sp, k = self.special, int(self.special.n)
        cols = _point_columns(
            _np(sp.u)[:, -1],
            sp.measures,
            sp.multipliers,
            self.branch.model,
            self.parameter,
            self.gear,
            k,
        )
        kinds = [int(x) for x in _np(sp.kind)[:k]]
        cols["type"] = [KIND_NAMES[x] for x in kinds]
        cols["surface"] = [GRAZING_SURFACE.get(x) for x in kinds]
        cols["interior"] = [x in INTERIOR_GRAZINGS for x in kinds]
        cols["precision"] = _np(sp.precision)[:k]
        cols["test_value"] = _np(sp.test_value)[:k]
        cols["converged"] = _np(sp.converged)[:k].astype(bool)
        cols["branch_index"] = _np(sp.index)[:k].astype(int)
        c = self._certificates
        cols["certified"], cols["reason"] = c.certified[:k], list(c.reason[:k])
        cols["grazing_induced"], cols["near_grazing"] = c.grazing_induced[:k], c.near_grazing[:k]
        cols["residual"] = c.residual[:k]
        mu = _np(sp.multipliers)[:k]
        cols["multipliers"] = [[[float(m.real), float(m.imag)] for m in row] for row in mu]
        cols["torus_ratio"] = [
            torus_ratio(row) if kind == NEIMARK_SACKER else None
            for row, kind in zip(mu, kinds, strict=True)
        ]
        return cols

    def special_points_table(self, as_frame: bool = False):
        """The refined special points, in branch order: a list of dicts (or a DataFrame).

        Keys: type (fold, period_doubling, neimark_sacker, branch_point, grazing), surface
        (contact_loss or back_flank for a grazing, else None), w, rpm, amplitude,
        dte_pp_um, multipliers ([[re, im], ...]), torus_ratio (at a Neimark–Sacker point:
        θ/2π of the critical multiplier pair, the new frequency over the forcing frequency;
        else None), precision (error bound in the continued
        parameter), converged (False: the refinement did not settle; the point is flagged,
        not a verified solution), certified (every check of its certificate passed:
        converged, shooting residual, on its bracket, the defining condition of its type;
        see hypoid_jax.continuation._certificate), reason (why not, else None),
        grazing_induced (its test function changes sign across a grazing, not through
        zero), near_grazing (the orbit passes within 1e-3 of a contact surface), residual
        (max |y(nT) − s|), branch_index (it lies between branch points branch_index − 1 and
        branch_index). Values are None where not available.
        """
        cols = self._special_columns()
        keys = ([self.parameter] if self.parameter != "w" else []) + list(SPECIAL_KEYS)
        if as_frame:
            import pandas as pd

            return pd.DataFrame({key: cols[key] for key in keys})
        return [{key: json_ready(cols[key][i]) for key in keys} for i in range(int(self.special.n))]

    @functools.cached_property
    def _hysteresis(self) -> Hysteresis:
        return hysteresis(self.branch, self.special, self.gear, self.bounds)

    def hysteresis(self) -> Hysteresis:
        """Jumps of quasi-static up- and down-sweeps over the range and the primary-resonance
        hysteresis width (the rule: the docstring of hypoid_jax.response._hysteresis)."""
        return self._hysteresis

    # -- text, plots, files ----------------------------------------------------------
    def summary(self) -> str:
        """A short text table: the run, the special points, the jumps, the hysteresis."""
        lo, hi = self.bounds
        p = "ω̄" if self.parameter == "w" else self.parameter
        phys = self.gear is not None and self.parameter == "w"
        df = self.to_dataframe()
        rng = f"{p} in [{lo:g}, {hi:g}]"
        if phys:
            rpm_lo, rpm_hi = float(self.gear.pinion_rpm(lo)), float(self.gear.pinion_rpm(hi))
            rng += f" (pinion {rpm_lo:.0f}–{rpm_hi:.0f} rpm)"
        lines = [
            f"Frequency response, period-{self.branch.n_periods} orbits, {rng}",
            f"{self.n_points} points ({int(df['stable'].sum())} stable); run: {self.result}",
            "",
            "Special points:",
        ]
        table = self.special_points_table()
        if table:
            head = f"  {'type':<34} {p:>9} {'rpm':>8} {'amplitude':>10}  certified"
            lines.append(head)
            doubtful = []
            for row in table:
                where = row["surface"] and row["surface"] + (
                    ", interior" if row["interior"] else ""
                )
                kind = row["type"] + (f" ({where})" if where else "")
                kind += " (grazing-induced)" if row["grazing_induced"] else ""
                rpm = f"{row['rpm']:8.0f}" if row["rpm"] is not None else f"{'-':>8}"
                amp = _fmt(row["amplitude"], 10, 4)
                ok = "yes" if row["certified"] else "NO"
                at = _fmt(row[self.parameter], 9, 5)
                lines.append(f"  {kind:<34} {at} {rpm} {amp}  {ok}")
                if not row["certified"]:
                    doubtful.append(f"  {row['type']} at {p} = {at.strip()}: {row['reason']}")
            if doubtful:
                lines += ["", "Not certified (do not trust these without a closer look):"]
                lines += doubtful
        else:
            lines.append("  none")
        h = self.hysteresis()
        for name, jumps in (("up-sweep", h.jump_up), ("down-sweep", h.jump_down)):
            lines += [
                "",
                f"Jumps, {name} ({p} {'increasing' if name == 'up-sweep' else 'decreasing'}):",
            ]
            if not jumps:
                lines.append("  none")
            for j in jumps:
                rpm = f" ({j.rpm:.0f} rpm)" if j.rpm is not None else ""
                to = f"{j.amplitude_to:.4f}" if j.amplitude_to is not None else "off the branch"
                lines.append(
                    f"  {p} = {j.w:.5f}{rpm} at {j.type}: amplitude {j.amplitude_from:.4f} -> {to}"
                )
        lines.append("")
        if h.band is None:
            lines.append("Primary-resonance hysteresis: none")
        else:
            rpm = f", {h.width_rpm:.0f} rpm" if h.width_rpm is not None else ""
            lines.append(
                f"Primary-resonance hysteresis: {p} {h.band[0]:.5f}–{h.band[1]:.5f}"
                f" (width {h.width:.5f}{rpm})"
            )
        return "\n".join(lines)

    def plot(self, ax=None, y: str = "amplitude", *, x="w", label=None, color=None, title=None):
        """Plot the curve (see hypoid_jax.response._plotting.plot_frc); returns the Axes."""
        from ._plotting import plot_frc

        return plot_frc(self, ax=ax, y=y, x=x, label=label, color=color, title=title)

    def plot_nvh(self, fig=None, title=None):
        """DTE, dynamic factor and peak mesh force against rpm along the run-up and
        run-down paths (see hypoid_jax.response._nvh_plots.plot_nvh); returns the Figure."""
        from ._nvh_plots import plot_nvh

        return plot_nvh(self, fig=fig, title=title)

    def plot_order_map(self, ax=None, sweep="up", title=None):
        """The DTE order spectrum against rpm along a run-up or run-down (see
        hypoid_jax.response._nvh_plots.plot_order_map); returns the Axes."""
        from ._nvh_plots import plot_order_map

        return plot_order_map(self, ax=ax, sweep=sweep, title=title)

    def to_json(self) -> dict:
        """The content of special_points.json (JSON-ready values)."""
        h = self.hysteresis()
        lo, hi = self.bounds

        def jump(j):
            return dict(j._asdict())

        return json_ready(
            {
                "parameter": self.parameter,
                "n_periods": self.branch.n_periods,
                "range": [lo, hi],
                "result": self.result,
                "points": self.n_points,
                "special_points": self.special_points_table(),
                "hysteresis": {
                    "jump_up": [jump(j) for j in h.jump_up],
                    "jump_down": [jump(j) for j in h.jump_down],
                    "width": h.width,
                    "band": list(h.band) if h.band else None,
                    "width_rpm": h.width_rpm,
                    "primary": list(h.primary) if h.primary else None,
                    "bands": [list(iv) for iv in h.bands],
                    "off_branch_up": [list(iv) for iv in h.off_branch_up],
                    "off_branch_down": [list(iv) for iv in h.off_branch_down],
                },
            }
        )

    def save(
        self, directory: str | os.PathLike, title: str | None = None, nvh: bool = False
    ) -> dict[str, Path]:
        """Write branch.csv, special_points.json and frc.png into `directory` (created);
        with `nvh` (a physical gear set) also nvh.png and orders.png (run-up and run-down
        paths against rpm, the DTE order map along the run-up). `title` heads the plots.

        Returns:
            {"branch": path, "special_points": path, "plot": path[, "nvh", "orders"]}.
        """
        from matplotlib.figure import Figure

        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        paths = {
            "branch": out / "branch.csv",
            "special_points": out / "special_points.json",
            "plot": out / "frc.png",
        }
        self.to_dataframe().to_csv(paths["branch"], index=False)
        with open(paths["special_points"], "w") as f:
            json.dump(self.to_json(), f, indent=2, allow_nan=False)
            f.write("\n")
        fig = Figure(figsize=(9, 5.5), layout="constrained")
        self.plot(ax=fig.add_subplot(), title=title)
        fig.savefig(paths["plot"], dpi=150)
        if nvh and self.gear is not None:
            paths["nvh"], paths["orders"] = out / "nvh.png", out / "orders.png"
            fig = Figure(figsize=(9, 9), layout="constrained")
            self.plot_nvh(fig=fig, title=title).savefig(paths["nvh"], dpi=120)
            fig = Figure(figsize=(9, 4.5), layout="constrained")
            self.plot_order_map(ax=fig.add_subplot(), title=title and f"run-up: {title}")
            fig.savefig(paths["orders"], dpi=120)
        return paths


def _fmt(x, width: int, digits: int) -> str:
    return f"{x:{width}.{digits}f}" if x is not None else f"{'-':>{width}}"
