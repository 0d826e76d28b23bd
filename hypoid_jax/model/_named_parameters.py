"""A flat, named view of GearParameters (for tables, JSON, design), with the names a
config file and a study use, so that a name copied from one is accepted by the others.

Every scalar of the :class:`GearParameters` pytree gets one name; harmonic arrays are
numbered from 1 (the harmonic order n). Values are SI unless the name says otherwise:

    mass (kg), mesh_stiffness (N/m), stiffness_ratio_<n> (-), stiffness_phase_<n> (rad),
    ste_amplitude_<n>_um (µm), ste_phase_<n> (rad), half_backlash_um (µm), zeta (-),
    mean_force (N), pinion_teeth, gear_teeth, and pinion_torque (N m: the mean force once
    more, as T_p = F_m R_bp, where the set knows its pinion base radius)

Values in these units come from :func:`named_values`, are set with :func:`with_named`, and a
gradient pytree (derivatives per SI unit, as :mod:`hypoid_jax.design._sensitivity` returns them)
becomes derivatives per named unit with :func:`named_gradient`: e.g. a derivative in µm per
metre of half backlash becomes ``half_backlash_um`` in µm per µm. Tooth counts are
integers; their entries are derivatives of the continuous formula (they enter the rpm only).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from ._params import GearParameters

_UM = 1e-6  # metres per µm


class _Entry(NamedTuple):
    name: str
    field: str
    index: int | None
    si_per_unit: float  # SI units in one named unit (1e-6 m per µm)


# (field, name or name template with {n}, SI per named unit), in pytree order.
_LAYOUT = (
    ("mass", "mass", 1.0),
    ("mesh_stiffness", "mesh_stiffness", 1.0),
    ("stiffness_ratio", "stiffness_ratio_{n}", 1.0),
    ("stiffness_phase", "stiffness_phase_{n}", 1.0),
    ("ste_amplitude", "ste_amplitude_{n}_um", _UM),
    ("ste_phase", "ste_phase_{n}", 1.0),
    ("half_backlash", "half_backlash_um", _UM),
    ("zeta", "zeta", 1.0),
    ("mean_force", "mean_force", 1.0),
    ("pinion_teeth", "pinion_teeth", 1.0),
    ("gear_teeth", "gear_teeth", 1.0),
)


def _entries(gear: GearParameters) -> list[_Entry]:
    out = []
    for field, name, scale in _LAYOUT:
        value = np.asarray(getattr(gear, field))
        if "{n}" in name:
            out += [_Entry(name.format(n=i + 1), field, i, scale) for i in range(value.shape[-1])]
        else:
            out.append(_Entry(name, field, None, scale))
    if gear.pinion_base_radius is not None:  # the load once more, as a torque (N per N m)
        out.append(_Entry("pinion_torque", "mean_force", None, 1.0 / gear.pinion_base_radius))
    return out


def parameter_names(gear: GearParameters) -> list[str]:
    """The names of every scalar parameter of `gear` (harmonic counts decide how many)."""
    return [e.name for e in _entries(gear)]


def _leaf(tree, e: _Entry):
    value = np.asarray(getattr(tree, e.field))
    return value if e.index is None else value[..., e.index]


def named_values(gear: GearParameters) -> dict[str, float]:
    """The parameter values in the units their names state (e.g. half_backlash_um in µm)."""
    # 15 significant digits: 20e-6 m / 1e-6 is 20.000000000000004, the value meant is 20
    return {e.name: float(f"{float(_leaf(gear, e)) / e.si_per_unit:.15g}") for e in _entries(gear)}


def named_gradient(gradient: GearParameters) -> dict[str, float]:
    """A gradient pytree (per SI unit) as derivatives per named unit.

    For a batch (a leading axis on every leaf) the values are NumPy arrays over the batch.
    """
    out = {}
    for e in _entries(gradient):
        value = _leaf(gradient, e) * e.si_per_unit
        out[e.name] = float(value) if np.ndim(value) == 0 else value
    return out


def with_named(gear: GearParameters, values: Mapping[str, float]) -> GearParameters:
    """`gear` with the named parameters set (values in the named units), validated.

    Raises:
        ValueError: an unknown name (the message lists the known ones), or an invalid value.
    """
    entries = {e.name: e for e in _entries(gear)}
    unknown = [k for k in values if k not in entries]
    if unknown:
        raise ValueError(f"unknown parameter name(s) {unknown}; known: {', '.join(entries)}")
    if {"mean_force", "pinion_torque"} <= values.keys():
        raise ValueError("give mean_force or pinion_torque, not both (one load)")
    fields = {f: np.array(getattr(gear, f), dtype=float) for f, _, _ in _LAYOUT}
    for name, value in values.items():
        e = entries[name]
        si = float(value) * e.si_per_unit
        if e.index is None:
            fields[e.field] = np.asarray(si)
        else:
            fields[e.field][e.index] = si
    return GearParameters(**fields, pinion_base_radius=gear.pinion_base_radius)  # validated


__all__ = ["named_gradient", "named_values", "parameter_names", "with_named"]
