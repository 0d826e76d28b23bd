"""Checkpoints of a continuation run: the loop state after a chunk, tied to its problem.

A checkpoint holds the state's leaves and a fingerprint (a hash of the model, the settings,
the period and the start guess); a run resumes only from its own problem's checkpoint.
"""

import hashlib
import os
import zipfile
from pathlib import Path

import jax
import numpy as np


def fingerprint(model, cont, n_periods, guess) -> str:
    """A hash of everything that determines the run (values and static settings)."""
    digest = hashlib.sha256()
    for tree in (model, cont, guess):
        leaves, treedef = jax.tree.flatten(tree)
        digest.update(str(treedef).encode())
        for leaf in leaves:
            a = np.asarray(leaf)
            digest.update(f"{a.dtype}{a.shape}".encode())
            digest.update(np.ascontiguousarray(a).tobytes())
    digest.update(f"n_periods={n_periods}".encode())
    return digest.hexdigest()


def save(path, state, fingerprint: str) -> None:
    """Write the loop state atomically (a temporary file, then a rename)."""
    path = Path(path)
    leaves = [np.asarray(x) for x in jax.tree.leaves(state)]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(
            f, fingerprint=np.asarray(fingerprint), **{f"leaf{i}": a for i, a in enumerate(leaves)}
        )
    os.replace(tmp, path)


def load(path, shape, fingerprint: str):
    """The saved state, checked against this run's fingerprint and state structure."""
    leaves_like, treedef = jax.tree.flatten(shape)
    try:
        with np.load(path) as data:
            saved = str(data["fingerprint"])
            leaves = [data[f"leaf{i}"] for i in range(len(leaves_like))]
            extra = len(data.files) - 1 - len(leaves_like)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:  # truncated
        raise ValueError(f"checkpoint {os.fspath(path)}: not a readable checkpoint ({e})") from None
    if saved != fingerprint:
        raise ValueError(
            f"checkpoint {os.fspath(path)} belongs to another problem or other settings;"
            " delete it or choose another checkpoint path"
        )
    bad = extra != 0 or any(
        a.shape != like.shape or a.dtype != like.dtype
        for a, like in zip(leaves, leaves_like, strict=True)
    )
    if bad:
        raise ValueError(
            f"checkpoint {os.fspath(path)} was written by another version of hypoid_jax;"
            " delete it to start afresh"
        )
    return jax.tree.unflatten(treedef, [jax.device_put(a) for a in leaves])
