"""The loci of an operating map, their codimension-two points, and their tables."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from ..model import GearParameters
from ..study import StudyParameter

CODIM2 = ("cusp", "generalized_period_doubling", "p_extremum", "grazing_fold", "grazing_flip")
_NEAR = 1e-3  # a grazing locus passing this close (ω̄ and scaled p) meets the event


@dataclasses.dataclass(frozen=True)
class LocusEvent:
    """A point on a locus where something changes (see _locus): its type, (ω̄, p), the
    contact surface for a grazing–fold/flip point, the arclength precision, and whether
    the refinement settled."""

    type: str
    w: float
    p: float
    surface: str | None
    precision: float
    converged: bool
    state: tuple[float, float]


@dataclasses.dataclass(frozen=True, eq=False)
class Locus:
    """One continued locus: its points in order, and how each end was reached.

    Attributes:
        id: its number in the map; type: fold, period_doubling or grazing; surface: the
        grazing's contact surface (contact_loss, back_flank) or None; period: in forcing
        periods. w, p, state ([X, X'] at mesh phase 0), multipliers, amplitude: per point.
        tangent: unit tangent in (X, X', ω̄, q), q = (p − p_base)/(p_max − p_min).
        flip_coefficient: on a period-doubling locus, c of the flip normal form
            η ↦ −η + cη³ (c > 0 supercritical, c < 0 subcritical); NaN elsewhere.
        ends: why the locus stopped at its first and at its last point.
        events: its LocusEvents.
    """

    id: int
    type: str
    surface: str | None
    period: int
    w: np.ndarray
    p: np.ndarray
    state: np.ndarray
    tangent: np.ndarray
    multipliers: np.ndarray
    amplitude: np.ndarray
    x_min: np.ndarray
    flip_coefficient: np.ndarray
    ends: tuple[str, str]
    events: tuple[LocusEvent, ...]
    p_scale: float
    problem: object = dataclasses.field(repr=False, default=None)

    @classmethod
    def join(cls, id_, type_, surface, period, problem, forward, backward) -> Locus:
        """The backward run reversed, then the forward run (both start at the start)."""

        def arr(name, dtype=float):
            back = getattr(backward, name)[1:][::-1]
            return np.asarray(back + getattr(forward, name), dtype=dtype)

        closed = forward.end.startswith("closed")
        if closed:  # the polyline closes: its first point once more at its end
            for name in ("z", "tangent", "multipliers", "amplitude", "x_min", "flip_c"):
                getattr(forward, name).append(getattr(forward, name)[0])
        z = arr("z")
        tangent = np.concatenate(
            [-np.asarray(backward.tangent[1:][::-1]).reshape(-1, 4), np.asarray(forward.tangent)]
        )
        p0, scale = float(problem.p0), float(problem.p_scale)
        events = tuple(
            LocusEvent(
                e.type,
                float(e.z[2]),
                p0 + scale * float(e.z[3]),
                e.surface,
                float(e.precision),
                bool(e.converged),
                (float(e.z[0]), float(e.z[1])),
            )
            for e in [*backward.events[::-1], *forward.events]
        )
        return cls(
            id=id_,
            type=type_,
            surface=surface,
            period=period,
            w=z[:, 2],
            p=p0 + scale * z[:, 3],
            state=z[:, :2],
            tangent=tangent,
            multipliers=arr("multipliers", complex),
            amplitude=arr("amplitude"),
            x_min=arr("x_min"),
            flip_coefficient=arr("flip_c"),
            ends=(backward.end or forward.end, forward.end),
            events=events,
            p_scale=scale,
            problem=problem,
        )

    @property
    def slope(self) -> np.ndarray:
        """dω̄/dp along the locus (inf where the locus turns in p)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.tangent[:, 2] / (self.tangent[:, 3] * self.p_scale)  # q = (p − p0)/scale

    def crossings(self, p_value: float) -> list[float]:
        """ω̄ where the locus crosses p = p_value (linear between its points)."""
        d = self.p - p_value
        out = []
        for i in np.nonzero(np.sign(d[:-1]) * np.sign(d[1:]) <= 0)[0]:
            if d[i] == d[i + 1]:
                continue
            f = d[i] / (d[i] - d[i + 1])
            out.append(float(self.w[i] + f * (self.w[i + 1] - self.w[i])))
        return sorted(set(out))

    def distance(self, state, w: float, p_value: float) -> float:
        """Distance in (X, X', ω̄, q) from a point to this locus' polyline (q scaled as
        the continuation scales it)."""
        z = np.column_stack([self.state, self.w, self.p / self.p_scale])
        x = np.array([*state, w, p_value / self.p_scale])
        a, d = z[:-1], np.diff(z, axis=0)
        f = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum((d * d).sum(1), 1e-300), 0, 1)
        return float(np.min(np.linalg.norm(a + f[:, None] * d - x, axis=1), initial=np.inf))

    def solve_at(self, p_value: float) -> list[float]:
        """ω̄ of every crossing of p = p_value, each corrected onto the locus (Newton on
        its defining system with p fixed, from the interpolated crossing); crossings whose
        corrector fails are left out."""
        from ._locus import solve_pinned

        q = (p_value - float(self.problem.p0)) / self.p_scale
        z = np.column_stack([self.state, self.w, (self.p - float(self.problem.p0)) / self.p_scale])
        d = z[:, 3] - q
        out = []
        for i in np.nonzero(np.sign(d[:-1]) * np.sign(d[1:]) <= 0)[0]:
            if d[i] == d[i + 1]:
                continue
            guess = z[i] + d[i] / (d[i] - d[i + 1]) * (z[i + 1] - z[i])
            w = solve_pinned(self.problem, guess, q)
            if w is not None and all(abs(w - v) > 1e-9 for v in out):
                out.append(w)
        return sorted(out)

    def __repr__(self) -> str:
        name = self.type + (f" ({self.surface})" if self.surface else "")
        return (
            f"Locus({self.id}: {name}, {len(self.w)} points, ω̄ {self.w.min():.4g}–"
            f"{self.w.max():.4g}, p {self.p.min():.4g}–{self.p.max():.4g})"
        )


def _rpm(system, param: StudyParameter, w, p):
    """Pinion rpm at (ω̄, p): ω_n and Z_p follow p when p is one of theirs."""
    k0, m, zp = (float(system.mesh_stiffness), float(system.mass), float(system.pinion_teeth))
    scale = param.scale
    if param.field == "mesh_stiffness":
        k0 = p * scale
    elif param.field == "mass":
        m = p * scale
    elif param.field == "pinion_teeth":
        zp = p
    return w * np.sqrt(k0 / m) / (2 * np.pi) / zp * 60.0


@dataclasses.dataclass(frozen=True, eq=False)
class OperatingMap:
    """The loci of one system over (ω̄, p) (see :func:`operating_map`).

    Attributes:
        system, param: the base set and the varied parameter; p_range, w_range: the box;
        base_value: p of the base set; seeds: the p values of the one-parameter curves
        the loci started from (the base value first); responses: those curves; loci: the
        Loci; evaluations: compiled corrections used; seconds: wall time of the map;
        regions: what a slow sweep meets, on a grid (Regions), or None.
    """

    system: object
    param: StudyParameter
    p_range: tuple[float, float]
    w_range: tuple[float, float]
    base_value: float
    loci: list
    responses: tuple
    seeds: tuple
    evaluations: int
    seconds: float
    regions: object = None

    @property
    def gear(self) -> GearParameters | None:
        return self.system if isinstance(self.system, GearParameters) else None

    def __repr__(self) -> str:
        kinds = {}
        for locus in self.loci:
            kinds[locus.type] = kinds.get(locus.type, 0) + 1
        listed = ", ".join(f"{n} {k}" for k, n in kinds.items()) or "no loci"
        return (
            f"OperatingMap({self.param.key} {self.p_range[0]:g}–{self.p_range[1]:g}"
            f" {self.param.unit}, ω̄ {self.w_range[0]:g}–{self.w_range[1]:g}: {listed},"
            f" {len(self.codim2_points())} codimension-two points)"
        )

    def summary(self) -> str:
        """A printable table of the loci and the codimension-two points."""
        unit = "" if self.param.unit == "-" else f" {self.param.unit}"
        lines = [
            f"Operating map over ω̄ {self.w_range[0]:g}–{self.w_range[1]:g} and {self.param.key}"
            f" {self.p_range[0]:g}–{self.p_range[1]:g}{unit} (seed curves at"
            f" {', '.join(f'{v:.4g}' for v in self.seeds)}{self._rows_text()}):"
            f" {len(self.loci)} loci,"
            f" {self.evaluations} corrections, {self.seconds:.1f} s",
            f"  {'id':>3} {'type':<28} {'P':>2} {'points':>6} {'ω̄ range':>17}"
            f" {'p range':>21}  ends",
        ]
        for l in self.loci:
            name = l.type + (f" ({l.surface})" if l.surface else "")
            lines.append(
                f"  {l.id:>3} {name:<28} {l.period:>2} {len(l.w):>6} {l.w.min():8.4f}–"
                f"{l.w.max():<8.4f} {l.p.min():10.4g}–{l.p.max():<10.4g}  {l.ends[0]}; {l.ends[1]}"
            )
        points = self.codim2_points()
        if points:
            lines.append("  codimension-two points (and extrema of loci in p):")
            for pt in points:
                meets = ", ".join(str(i) for i in pt["loci"])
                surface = f" ({pt['surface']})" if pt["surface"] else ""
                refined = "" if pt["converged"] else "  (not refined: at a locus point next to it)"
                lines.append(
                    f"    {pt['type'] + surface:<28} ω̄ {pt['w']:.6f}  {self.param.key}"
                    f" {pt['p']:.6g}  on loci {meets}{refined}"
                )
        lines.append("  Neimark–Sacker loci cannot occur here (det Φ = exp(−2ζnT) < 1).")
        return "\n".join(lines)

    def _rows_text(self) -> str:
        return "" if self.regions is None else f" and {len(self.regions.p)} shading curves"

    def to_dataframe(self):
        """One row per locus point (see the README's loci.csv columns)."""
        import pandas as pd

        frames = []
        for locus in self.loci:
            mu = locus.multipliers
            cols = {
                "locus": locus.id,
                "type": locus.type,
                "surface": locus.surface,
                "period": locus.period,
                "w": locus.w,
                "p": locus.p,
                self.param.key: locus.p,
            }
            if self.gear is not None:
                cols["rpm"] = _rpm(self.gear, self.param, locus.w, locus.p)
                b = float(self.gear.half_backlash)
                cols["dte_pp_um"] = 2e6 * b * locus.amplitude
            cols["amplitude"] = locus.amplitude
            cols.update(
                {
                    "mu1_re": mu[:, 0].real,
                    "mu1_im": mu[:, 0].imag,
                    "mu2_re": mu[:, 1].real,
                    "mu2_im": mu[:, 1].imag,
                }
            )
            cols["slope_dw_dp"] = locus.slope
            cols["flip_coefficient"] = locus.flip_coefficient
            frames.append(pd.DataFrame(cols))
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()

    def codim2_points(self) -> list[dict]:
        """Cusps, generalized period doublings, extrema of loci in p, grazing–fold and
        grazing–flip points."""
        points = []
        for locus in self.loci:
            for e in locus.events:
                if e.type not in CODIM2:
                    continue
                meets = [locus.id]
                if e.type.startswith("grazing_"):
                    meets += self._grazing_loci_near(e)
                row = {
                    "type": e.type,
                    "w": e.w,
                    "p": e.p,
                    "loci": meets,
                    "locus_type": locus.type,
                    "surface": e.surface,
                    "precision": e.precision,
                    "converged": e.converged,
                }
                if self.gear is not None:
                    row["rpm"] = float(_rpm(self.gear, self.param, e.w, e.p))
                points.append(row)
        return points

    def _grazing_loci_near(self, event) -> list[int]:
        found = []
        for locus in self.loci:
            if locus.type != "grazing" or locus.surface != event.surface:
                continue
            d = np.hypot(locus.w - event.w, (locus.p - event.p) / locus.p_scale)
            if d.min() < _NEAR:
                found.append(locus.id)
        return found

    def plot(self, ax=None, title=None):
        from ._plot import plot_map

        return plot_map(self, ax=ax, title=title)

    def to_json(self) -> dict:
        return {
            "parameter": self.param.key,
            "unit": self.param.unit,
            "p_range": list(self.p_range),
            "w_range": list(self.w_range),
            "base_value": self.base_value,
            "loci": [
                {
                    "id": l.id,
                    "type": l.type,
                    "surface": l.surface,
                    "period": l.period,
                    "points": len(l.w),
                    "ends": list(l.ends),
                }
                for l in self.loci
            ],
            "points": self.codim2_points(),
            "note": (
                "Neimark–Sacker loci and their codimension-two points cannot occur in"
                " this one-degree-of-freedom model: det Φ = exp(−2ζnT) < 1, so no"
                " complex pair reaches the unit circle; nor can fold–flip or 1:1"
                " points (μ1 μ2 = ±1)."
            ),
        }

    def save(self, out: str | os.PathLike, plot: bool = True) -> Path:
        """Write loci.csv, codim2.json (and map.png) into the folder `out`."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self.to_dataframe().to_csv(out / "loci.csv", index=False)
        (out / "codim2.json").write_text(json.dumps(self.to_json(), indent=2) + "\n")
        if plot:
            import matplotlib.pyplot as plt

            fig, _ = self.plot()
            fig.savefig(out / "map.png", dpi=130)
            plt.close(fig)
        return out

    @property
    def response(self):
        """The one-parameter curve at the base value."""
        return self.responses[0]
