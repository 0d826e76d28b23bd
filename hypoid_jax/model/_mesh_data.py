"""Loaded tooth-contact data: sampled mesh stiffness and STE curves, fitted by Fourier series.

Loaded tooth contact analysis gives k and the STE as sampled curves over one mesh cycle (or
over a pinion revolution), often one curve per torque. A CSV file holds them, one row per
sample, with a header naming the columns:

    mesh_phase_rad   the mesh phase θ (one mesh cycle is 2π), or
    pinion_angle_deg the pinion rotation (one mesh cycle is 360/Z_p degrees; a whole
                     revolution may be given: only the mesh orders are fitted, the rest is
                     reported as the fit error)
    stiffness_N_per_m the mesh stiffness k
    ste_um            the static transmission error e (µm)
    torque_Nm         optional: the pinion torque of each curve (several curves in one file)

Each curve is fitted by least squares with a mean and `harmonics` mesh harmonics,
k = k0 (1 + Σ a_n cos(nθ + φ_n)) and e = ē + Σ e_n cos(nθ + ψ_n) (the mean ē of the STE
does not excite the pair). With several torques the Fourier coefficients are interpolated
linearly in torque at the gear set's torque (no extrapolation).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import io
import math
import os

import numpy as np

_ANGLES = {"mesh_phase_rad": None, "pinion_angle_deg": "deg"}
_REQUIRED = ("stiffness_N_per_m", "ste_um")
_TORQUE = "torque_Nm"


class MeshDataError(ValueError):
    """Unreadable or unusable tooth-contact data; the message names the file."""


@dataclasses.dataclass(frozen=True)
class MeshFit:
    """The fitted series at one torque, in the units of :func:`gear_parameters`.

    Attributes:
        mesh_stiffness: k0 (N/m).
        stiffness_harmonics: [[k_n/k0, φ_n], ...].
        ste_harmonics: [[e_n (m), ψ_n], ...].
        stiffness_error, ste_error: largest |sample − fit| of the curves used, relative to
            the peak-to-peak of the samples (0 for a curve that is exactly a series).
        torques: the torques of the curves in the file (empty: one curve).
        data: the file it was fitted to (a study refits it at each set's torque).
    """

    mesh_stiffness: float
    stiffness_harmonics: list
    ste_harmonics: list
    stiffness_error: float
    ste_error: float
    torques: tuple = ()
    data: MeshData | None = dataclasses.field(default=None, repr=False, compare=False)


def _parse(name: str, raw: bytes) -> dict[str, np.ndarray]:
    try:
        rows = list(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))
    except UnicodeDecodeError as e:
        raise MeshDataError(f"mesh data {name}: not UTF-8 text ({e.reason})") from None
    if len(rows) < 2:
        raise MeshDataError(f"mesh data {name}: needs a header and samples")
    header = [h.strip() for h in rows[0]]
    angle = [h for h in header if h in _ANGLES]
    missing = [h for h in _REQUIRED if h not in header]
    if len(angle) != 1 or missing:
        want = "one of mesh_phase_rad / pinion_angle_deg" if len(angle) != 1 else missing[0]
        raise MeshDataError(f"mesh data {name}: needs the column {want}; has {header}")
    columns = {}
    for j, h in enumerate(header):
        try:
            columns[h] = np.array([float(r[j]) for r in rows[1:] if r], dtype=float)
        except (ValueError, IndexError):
            raise MeshDataError(f"mesh data {name}: column {h} holds a non-number") from None
        if not np.all(np.isfinite(columns[h])):
            raise MeshDataError(f"mesh data {name}: column {h} holds a non-finite value")
    columns["angle"] = columns.pop(angle[0])
    columns["angle_unit"] = _ANGLES[angle[0]]
    return columns


def _design(theta: np.ndarray, harmonics: int) -> np.ndarray:
    n = np.arange(1, harmonics + 1)
    return np.hstack(
        [np.ones((theta.size, 1)), np.cos(np.outer(theta, n)), np.sin(np.outer(theta, n))]
    )


def _fit(theta, values, harmonics: int, name: str, what: str):
    """(coefficients [c0, a_1..a_N, b_1..b_N], relative error) of one sampled curve."""
    if theta.size < 2 * harmonics + 1:
        raise MeshDataError(
            f"mesh data {name}: {theta.size} samples of {what} cannot fit {harmonics} harmonics"
            f" (needs at least {2 * harmonics + 1})"
        )
    a = _design(theta, harmonics)
    coeff, *_ = np.linalg.lstsq(a, values, rcond=None)
    spread = np.ptp(values)
    error = float(np.max(np.abs(a @ coeff - values)) / spread) if spread > 0 else 0.0
    return coeff, error


def _pairs(coeff, harmonics: int, scale: float) -> list[list[float]]:
    """[[amplitude·scale, phase], ...] of A cos nθ + B sin nθ = R cos(nθ + φ)."""
    cos, sin = coeff[1 : harmonics + 1], coeff[harmonics + 1 :]
    pairs = zip(cos, sin, strict=True)
    return [[float(math.hypot(c, s) * scale), float(math.atan2(-s, c))] for c, s in pairs]


@dataclasses.dataclass(frozen=True, eq=False)
class MeshData:
    """A tooth-contact file, read and checked once; :meth:`fit` at any torque."""

    path: str
    columns: dict
    digest: str  # sha256 of the file: a study that reads it knows when it changed

    @classmethod
    def read(cls, path) -> MeshData:
        name = os.fspath(path)
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except OSError as e:
            raise MeshDataError(f"mesh data {name}: cannot read: {e.strerror}") from None
        return cls(name, _parse(name, raw), hashlib.sha256(raw).hexdigest())

    @property
    def torques(self) -> np.ndarray:
        return np.unique(self.columns[_TORQUE]) if _TORQUE in self.columns else np.zeros(0)

    def fit(self, harmonics: int, pinion_teeth: int, torque: float | None = None) -> MeshFit:
        """The fitted series (at `torque`, if the file has several; see the module doc)."""
        return _fit_at(self, harmonics, pinion_teeth, torque)

    @functools.cache  # noqa: B019 - one per file and setting; a study asks once per set
    def curve_fits(self, harmonics: int, pinion_teeth: int) -> list[tuple]:
        """(stiffness coefficients, STE coefficients, their errors) of every curve, in
        torque order (one entry without a torque column)."""
        if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 1:
            raise MeshDataError(f"mesh data {self.path}: harmonics must be an integer >= 1")
        columns, name = self.columns, self.path
        angle = columns["angle"]
        theta = np.deg2rad(angle) * pinion_teeth if columns["angle_unit"] == "deg" else angle
        torques = self.torques
        groups = (
            [np.ones(theta.size, bool)]
            if torques.size == 0
            else [columns[_TORQUE] == t for t in torques]
        )
        fits = []
        for rows in groups:
            k, k_err = _fit(
                theta[rows], columns["stiffness_N_per_m"][rows], harmonics, name, "stiffness"
            )
            e, e_err = _fit(theta[rows], columns["ste_um"][rows] * 1e-6, harmonics, name, "STE")
            fits.append((k, e, k_err, e_err))
        return fits


def fit_mesh_data(path, harmonics: int, pinion_teeth: int, torque: float | None = None) -> MeshFit:
    """Fit the file's stiffness and STE curves (at `torque`, if the file has several).

    Raises:
        MeshDataError: a bad file, too few samples, a torque outside the file's, or a mean
            stiffness that is not positive (a series that is not positive over the whole
            mesh cycle is refused where the gear set is built).
    """
    return MeshData.read(path).fit(harmonics, pinion_teeth, torque)


def _fit_at(data: MeshData, harmonics: int, pinion_teeth: int, torque) -> MeshFit:
    name, torques = data.path, data.torques
    fits = data.curve_fits(harmonics, pinion_teeth)
    if torques.size <= 1:
        k, e, k_err, e_err = fits[0]
    else:
        if torque is None:
            raise MeshDataError(
                f"mesh data {name}: curves at several torques need the set's pinion torque"
                " (give pinion_torque and pinion_base_radius)"
            )
        if not torques[0] <= torque <= torques[-1]:
            raise MeshDataError(
                f"mesh data {name}: torque {torque:g} N m lies outside the file's"
                f" {torques[0]:g}–{torques[-1]:g} N m (no extrapolation)"
            )
        j = min(int(np.searchsorted(torques, torque, side="right")), torques.size - 1)
        i = j - 1
        t = (torque - torques[i]) / (torques[j] - torques[i])
        k = (1 - t) * fits[i][0] + t * fits[j][0]
        e = (1 - t) * fits[i][1] + t * fits[j][1]
        k_err, e_err = max(fits[i][2], fits[j][2]), max(fits[i][3], fits[j][3])
    k0 = float(k[0])
    if not k0 > 0:
        raise MeshDataError(f"mesh data {name}: the mean stiffness is not positive ({k0:g} N/m)")
    return MeshFit(
        data=data,
        mesh_stiffness=k0,
        stiffness_harmonics=_pairs(k, harmonics, 1.0 / k0),
        ste_harmonics=_pairs(e, harmonics, 1.0),
        stiffness_error=k_err,
        ste_error=e_err,
        torques=tuple(float(x) for x in torques),
    )
