"""A study's directory: one file pair per finished chunk, written atomically, and the tables.

Layout of ``DIR``:

    study.json            the definition (parameters, sets, range, settings) and its fingerprint
    sets.csv              one row per parameter set (column ``set`` and the varied parameters)
    chunks/cNNNNN.npz     per chunk: the batched Branch buffers and the per-point columns
    chunks/cNNNNN.json    per chunk: the summary rows and special points (written last: a
                          chunk counts as done once its .json exists)
    summary.csv           one row per set: the parameters and the summary (see
                          hypoid_jax.study._summary); also summary.parquet when pyarrow is there
    special_points.csv    every refined special point, with its set number
    branches.nc           every branch on a common ``point`` dimension, NaN padded (xarray)

Every file is written to a temporary name and renamed, so an interrupted run leaves either
a whole chunk or none; a rerun with the same definition computes only the missing chunks.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import warnings
import zipfile
from pathlib import Path

import numpy as np

from ._worker import POINT_COLUMNS

FORMAT = 1
_META = ("index", "sets", "summary", "special", "seconds", "cpu_seconds")


@contextlib.contextmanager
def atomic_path(path: Path):
    """A temporary path beside `path`; renamed over `path` when the block succeeds."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write(path: Path, write) -> None:
    """Call write(file) on a temporary file beside `path`, then rename it over `path`."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())


def _json_ready(x):
    if isinstance(x, dict):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_ready(v) for v in x]
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating | float):
        return float(x) if math.isfinite(float(x)) else None
    return x


def write_json(path: Path, data) -> None:
    text = json.dumps(_json_ready(data), indent=1, allow_nan=False) + "\n"
    atomic_write(path, lambda f: f.write(text.encode()))


def chunk_paths(directory: Path, index: int) -> tuple[Path, Path]:
    stem = directory / "chunks" / f"c{index:05d}"
    return stem.with_suffix(".npz"), stem.with_suffix(".json")


def write_chunk(directory: Path, result: dict, fingerprint: str) -> None:
    """Write one finished chunk: arrays first, then the .json that marks it done."""
    npz, meta = chunk_paths(directory, result["index"])
    npz.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"leaf{i}": a for i, a in enumerate(result["leaves"])}
    arrays.update({f"point_{k}": v for k, v in result["points"].items()})
    atomic_write(npz, lambda f: np.savez_compressed(f, **arrays))
    record = {k: result[k] for k in _META}
    record.update(fingerprint=fingerprint, format=FORMAT, leaves=len(result["leaves"]))
    write_json(meta, record)


def done_chunks(directory: Path, fingerprint: str) -> set[int]:
    """Numbers of the chunks finished by a run of the same study and still whole.

    A chunk whose files cannot be read back completely (truncated, corrupted) is deleted
    with a warning naming it, so that the run computes it again.
    """
    found = set()
    for meta in sorted((directory / "chunks").glob("c*.json")):
        npz = meta.with_suffix(".npz")
        try:
            record = json.loads(meta.read_text())
            if record.get("fingerprint") != fingerprint:
                continue
            _check_arrays(npz, record)
            found.add(int(record["index"]))
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as e:
            warnings.warn(
                f"study chunk {meta.with_suffix('')} is damaged ({type(e).__name__}: {e});"
                " computing it again",
                stacklevel=2,
            )
            meta.unlink(missing_ok=True)
            npz.unlink(missing_ok=True)
    return found


def _check_arrays(npz: Path, record: dict) -> None:
    """Read every array of a chunk file (zip CRCs included); raise if any is missing."""
    with np.load(npz) as data:
        names = set(data.files)
        for name in data.files:
            data[name]
    want = {f"leaf{i}" for i in range(record["leaves"])}
    want |= {f"point_{k}" for k in POINT_COLUMNS}
    if not want <= names:
        raise ValueError(f"arrays missing from {npz.name}")


def read_chunk_meta(directory: Path, index: int) -> dict:
    return json.loads(chunk_paths(directory, index)[1].read_text())


def read_chunk_arrays(directory: Path, index: int) -> dict:
    with np.load(chunk_paths(directory, index)[0]) as data:
        return {k: data[k] for k in data.files}


def branch_of(arrays: dict, j: int, like):
    """Member j of the batched Branch stored in a chunk's arrays; `like` is a Branch of
    the same structure (e.g. from eval_shape), whose leaves are replaced."""
    import jax

    leaves, treedef = jax.tree.flatten(like)
    stored = [np.asarray(arrays[f"leaf{i}"][j]) for i in range(len(leaves))]
    if len(arrays) - sum(k.startswith("point_") for k in arrays) != len(leaves):
        raise ValueError("the chunk file was written by another version of hypoid_jax")
    return jax.tree.unflatten(treedef, stored)


# -- the tables --------------------------------------------------------------------------


def assemble(directory: Path, sets, n_chunks: int, attrs: dict):
    """Write summary.csv (+ .parquet), special_points.csv and branches.nc from the chunks.

    Args:
        sets: DataFrame of the parameter sets (column ``set`` and one per parameter).
        attrs: study-wide attributes for branches.nc (range, n_periods, ...).

    Returns:
        The summary DataFrame.
    """
    import pandas as pd

    rows, special, points, index = [], [], {}, []
    for k in range(n_chunks):
        meta = read_chunk_meta(directory, k)
        arrays = read_chunk_arrays(directory, k)
        for j, s in enumerate(meta["sets"]):
            rows.append({"set": s, **meta["summary"][j]})
            special += [{"set": s, **row} for row in meta["special"][j]]
            index.append(s)
        for col in POINT_COLUMNS:
            points.setdefault(col, []).append(arrays[f"point_{col}"])
    summary = pd.DataFrame(rows)
    summary = sets.merge(summary, on="set", how="left").sort_values("set")
    summary = summary.reset_index(drop=True)
    _write_frame(summary, directory / "summary.csv", directory / "summary.parquet")
    sp = pd.DataFrame(special)
    if len(sp):
        sp["multipliers"] = sp["multipliers"].map(json.dumps)
    else:
        sp = pd.DataFrame(columns=["set", "type", "w"])
    _write_frame(sp, directory / "special_points.csv", None)
    _write_branches(directory / "branches.nc", sets, summary, special, points, index, attrs)
    return summary


def _write_frame(df, csv: Path, parquet: Path | None) -> None:
    atomic_write(csv, lambda f: df.to_csv(f, index=False))
    if parquet is None:
        return
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return
    atomic_write(parquet, lambda f: df.to_parquet(f, index=False))


def _write_branches(path: Path, sets, summary, special, points, index, attrs) -> None:
    import xarray as xr

    order = np.argsort(index)
    width = max(a.shape[1] for a in points[POINT_COLUMNS[0]])

    def padded(blocks, fill):
        out = [np.pad(b, ((0, 0), (0, width - b.shape[1])), constant_values=fill) for b in blocks]
        return np.concatenate(out)[order]

    data = {}
    for col in POINT_COLUMNS:
        fill = -1 if col == "regime_code" else np.nan
        data[col] = (("set", "point"), padded(points[col], fill))
    from ..engine import REGIME_NAMES

    n_sp = max([sum(1 for r in special if r["set"] == s) for s in sets["set"]] + [1])
    sp_w = np.full((len(sets), n_sp), np.nan)
    sp_amp = np.full((len(sets), n_sp), np.nan)
    sp_type = np.full((len(sets), n_sp), "", dtype=object)
    counts = dict.fromkeys(sets["set"], 0)
    for r in special:
        i, j = int(r["set"]), counts[r["set"]]
        counts[r["set"]] += 1
        sp_w[i, j] = np.nan if r["w"] is None else r["w"]
        sp_amp[i, j] = np.nan if r["amplitude"] is None else r["amplitude"]
        kind = r["type"] + (f":{r['surface']}" if r.get("surface") else "")
        sp_type[i, j] = kind
    data["special_w"] = (("set", "special"), sp_w)
    data["special_amplitude"] = (("set", "special"), sp_amp)
    data["special_type"] = (("set", "special"), sp_type.astype(str))
    for col in ("n_points", "peak_w", "peak_amplitude", "hysteresis_width"):
        data[col] = (("set",), summary[col].to_numpy(dtype=float))
    data["result"] = (("set",), summary["result"].astype(str).to_numpy())
    coords = {"set": sets["set"].to_numpy()}
    for col in sets.columns:
        if col != "set":
            coords[col] = ("set", sets[col].to_numpy(dtype=float))
    ds = xr.Dataset(data, coords=coords, attrs=_json_ready(attrs))
    ds["regime_code"].attrs.update(
        flag_values=np.arange(len(REGIME_NAMES), dtype=np.int8),
        flag_meanings=" ".join(REGIME_NAMES),
        padding=-1,
    )
    ds["stable"].attrs["meaning"] = "1 stable, 0 unstable, NaN padding"
    ds.attrs = {
        k: json.dumps(v) if not isinstance(v, str | int | float) else v for k, v in ds.attrs.items()
    }
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4")
