"""Skip tracing on later runs: compiled loop functions kept as serialized `jax.export` modules.

JAX's persistent compilation cache saves XLA compiles, but every new process still traces the
Python (diffrax, the continuation machine), which takes seconds. When the persistent cache is
on (the CLI turns it on), `exported(fn)` stores the traced function as a serialized StableHLO
module next to it, keyed by the static structure and the array shapes of its arguments and
by a hash of this package's source and the library versions; a later process deserializes it
and goes straight to the (cached) compile. Anything that cannot be exported (e.g. equinox's
runtime checks in "raise" mode insert host callbacks) falls back to `eqx.filter_jit`.

A caller that can name the static part of the arguments more cheaply than by building it
(the orbit command: its Shooting settings, whose solver classes import diffrax) uses
:meth:`exported.by_alias`: a small alias file maps that name to the module's key, and a later
process runs the module on the array leaves alone.
"""

import contextlib
import functools
import hashlib
import importlib.metadata
import operator
import os
from pathlib import Path

import equinox as eqx
import jax
from jax import export

_PACKAGES = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax")


def package_sources() -> list[Path]:
    """Every module of the package: the wings above this one define what is exported (the
    continuation loop), so a change anywhere must give new keys."""
    return sorted(Path(__file__).resolve().parents[1].rglob("*.py"))


@functools.cache
def _source_fingerprint() -> str:
    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in package_sources():
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    for name in _PACKAGES:
        digest.update(f"{name}={importlib.metadata.version(name)}".encode())
    return digest.hexdigest()


def _signature(leaves, treedef, static) -> str:
    """The static structure, static values and array shapes of arguments, as a string
    (from their array leaves and structure, and their static part)."""
    static_leaves, static_def = jax.tree.flatten(static)
    # str(treedef) carries the static fields; avoid equinox's (slow) pretty repr. The backend
    # too: a module is lowered for one platform (and the solver's code depends on it), while
    # a cache directory may be shared by CPU and GPU machines.
    return repr(
        (jax.default_backend(), str(treedef), str(static_def), [repr(x) for x in static_leaves])
        + tuple((x.shape, str(x.dtype)) for x in leaves)
    )


def _key(signature: str) -> str:
    """The cache key of a signature, with this package's source and the library versions."""
    return hashlib.sha256((_source_fingerprint() + signature).encode()).hexdigest()[:32]


def _write_whole(path: Path, data: bytes | str) -> None:
    """Write `path` through a temporary file: processes may write the same entry at once."""
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    if isinstance(data, str):
        tmp.write_text(data)
    else:
        tmp.write_bytes(data)
    tmp.replace(path)


def _cache_dir() -> Path | None:
    if not jax.config.jax_enable_compilation_cache:
        return None
    directory = jax.config.jax_compilation_cache_dir
    return Path(directory) / "exported" if directory else None


def _on(x, device) -> bool:
    """Whether x is an array committed to `device` alone."""
    return isinstance(x, jax.Array) and x.committed and x.devices() == {device}


class exported:
    """`fn(state, *rest) -> state'` with the same structure, jitted and export-cached.

    With ``returns_dict=True``, `fn(*args)` returns instead a flat dict of arrays (a
    structure the export format keeps), e.g. the numbers a command prints.
    """

    def __init__(self, fn, returns_dict: bool = False):
        self.fn = fn
        self.returns_dict = returns_dict
        self.jitted = eqx.filter_jit(fn)
        self._calls = {}
        functools.update_wrapper(self, fn)

    def __call__(self, *args):
        return self.specialised(*args)(*args)

    def by_alias(self, alias, arrays: tuple, make_args):
        """`fn(*make_args())` (``returns_dict`` functions only), with `make_args` not called
        when an earlier process recorded the module under this alias.

        Args:
            alias: a value whose repr, with this package's source, the library versions and
                the structure of `arrays`, determines the static part of `make_args()` (the
                orbit command: its period, Newton cap and transient length).
            arrays: the parts of `make_args()` that hold all its array leaves, in the same
                order (checked, identity, before an alias is written).
            make_args: builds the arguments.
        """
        directory = _cache_dir()
        if directory is None or not self.returns_dict:
            return self(*make_args())
        dynamic, static = eqx.partition(arrays, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        name = _key(repr(alias) + _signature(leaves, treedef, static))
        link = directory / f"{self.fn.__name__}-{name}.alias"
        call = self._by_link(directory, link, leaves)
        if call is not None:
            return call(*jax.device_put(leaves, jax.devices()[0]))
        args = make_args()
        run = self.specialised(*args)
        out = run(*args)
        key = getattr(run, "key", None)
        full = jax.tree.leaves(eqx.filter(args, eqx.is_array))
        if key is not None and len(full) == len(leaves) and all(map(operator.is_, full, leaves)):
            with contextlib.suppress(OSError):  # no alias: the next run builds its arguments
                _write_whole(link, key)
        return out

    def _by_link(self, directory, link, leaves):
        """The compiled call recorded under `link` if it takes these leaves, else None."""
        try:
            key = link.read_text().strip()
        except OSError:
            return None
        call = self._calls.get(key)
        if call is None:
            try:
                module = export.deserialize(
                    bytearray(self._module_path(directory, key).read_bytes())
                )
            except Exception:  # noqa: BLE001 - missing or damaged: build the arguments
                return None
            avals = [(tuple(a.shape), str(a.dtype)) for a in module.in_avals]
            if avals != [(tuple(x.shape), str(x.dtype)) for x in leaves]:
                return None
            call = self._calls[key] = jax.jit(module.call)
        return call or None

    def specialised(self, *args):
        """The function for arguments of the structure, static values and shapes of `args`.

        Its cache key is computed once here: a host loop that calls a small compiled
        function a thousand times (a locus corrector) would otherwise spend its time on
        the key's hashing. When export-cached, its `flat` attribute is the compiled call on
        the arguments' array leaves, in order (without the cache: no such attribute)."""
        directory = _cache_dir()
        if directory is None:
            return self.jitted
        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        key = _key(_signature(leaves, treedef, static))
        call = self._calls.get(key)
        if call is None:
            call = self._load_or_export(directory, key, leaves, treedef, static)
            self._calls[key] = call
        if call is False:
            return self.jitted
        device = jax.devices()[0]

        def run(*args_):
            # Commit every input to the default device, as the outputs of `call` are: a
            # fresh (uncommitted) state and a returned (committed) one would otherwise
            # compile twice.
            leaves_ = jax.tree.leaves(eqx.filter(args_, eqx.is_array))
            # (a returned state is committed there already: putting its ~200 leaves again
            # cost ~3 ms a call)
            out = call(*(x if _on(x, device) else jax.device_put(x, device) for x in leaves_))
            if self.returns_dict:
                return out
            state_dynamic, state_static = eqx.partition(args_[0], eqx.is_array)
            structure = jax.tree.structure(state_dynamic)
            return eqx.combine(jax.tree.unflatten(structure, out), state_static)

        run.flat = call  # on the array leaves of the arguments (all host or all committed)
        run.key = key
        return run

    def _module_path(self, directory: Path, key: str) -> Path:
        return directory / f"{self.fn.__name__}-{key}.jaxexport"

    def _load_or_export(self, directory, key, leaves, treedef, static):
        path = self._module_path(directory, key)
        try:
            if path.exists():
                try:
                    return jax.jit(export.deserialize(bytearray(path.read_bytes())).call)
                except Exception:  # noqa: BLE001 - a damaged entry (truncated): export anew
                    path.unlink(missing_ok=True)
            fn, returns_dict = self.fn, self.returns_dict

            def flat(*flat_leaves):
                args = eqx.combine(jax.tree.unflatten(treedef, flat_leaves), static)
                out = fn(*args)
                return dict(out) if returns_dict else jax.tree.leaves(eqx.filter(out, eqx.is_array))

            specs = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
            module = export.export(jax.jit(flat))(*specs)
            directory.mkdir(parents=True, exist_ok=True)
            _write_whole(path, module.serialize())
            return jax.jit(module.call)
        except Exception:  # noqa: BLE001 - any export problem means: use plain jit
            return False
