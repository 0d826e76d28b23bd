"""Running a study: chunks in this process, in local worker processes, or on a Dask cluster.

The sets are cut into chunks of `chunk_size` (in order, so neighbours in a grid, which have
similar curves and so similar work under vmap, share a chunk). Each chunk is one call of
the vmapped, jitted continuation (:mod:`hypoid_jax.study._worker`); its files are written
the moment it comes back (:mod:`hypoid_jax.study._store`), so an interrupted study loses
only the chunks in flight, and a rerun with the same definition computes only the rest.

Local workers are fresh processes (spawned, never forked: JAX is not fork-safe), one XLA
thread each, with equinox's runtime checks in NaN mode and JAX's persistent compilation
cache on, so that only the first process on a machine ever compiles the batch (the cache
key is shared). On a Dask cluster each chunk is one task; the workers need hypoid_jax
installed, and they send results back to this process, which writes every file.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from ._parameters import StudyError
from ._store import FORMAT, assemble, done_chunks, write_chunk, write_json
from ._study import Study
from ._worker import solve_chunk

DEFAULT_CHUNK = 4
DEFAULT_WORKERS = 2
_WORKER_ENV = {
    "EQX_ON_ERROR": "nan",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    # the pool's semaphore tracker outlives a killed parent; its "leaked semaphore" warning
    # would be the one line on the terminal after kill -9 (the OS frees them anyway)
    "PYTHONWARNINGS": "ignore::UserWarning:multiprocessing.resource_tracker",
}
# One XLA thread per worker. Only "--" words are flags: XLA stops reading XLA_FLAGS at the
# first word without them, so a stray word here would drop the package's own options that
# follow it (they made every worker's curve ~2.5x slower until 2026-12-25).
_XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false"


def fingerprint(study: Study, chunk_size: int) -> str:
    """A hash of everything that determines the files of a study."""
    from ..continuation import fingerprint

    core = fingerprint(
        tuple(study.systems),
        study.resolved_continuation,
        study.n_periods,
        np.asarray([chunk_size, FORMAT, study.w_min, study.w_max], dtype=float),
    )
    names = json.dumps([study.keys, study.physical])
    return hashlib.sha256((core + names).encode()).hexdigest()


def _chunks(n: int, size: int) -> list[list[int]]:
    return [list(range(i, min(n, i + size))) for i in range(0, n, size)]


def _task(study: Study, index: int, sets: list[int], size: int) -> dict:
    systems = [jax.tree.map(np.asarray, study.systems[i]) for i in sets]
    return {
        "index": index,
        "sets": sets,
        "systems": systems,
        "size": size,
        "w_min": float(study.w_min),
        "n_periods": int(study.n_periods),
        "continuation": study.resolved_continuation,
        "client": (socket.gethostname(), os.getpid()),
    }


# -- worker process set-up ---------------------------------------------------------------


@functools.cache
def prepare_worker(cache: bool = True) -> None:
    """Once per worker process: equinox checks as NaNs, persistent compilation cache."""
    from ..engine import configure_cache, env_flag, errors_as_nan

    errors_as_nan()
    configure_cache(enabled=cache and not env_flag("HYPOID_JAX_NO_CACHE"))


def _pool_worker(cache: bool, parent: int) -> None:
    """Initializer of a local pool's worker: prepare_worker, and exit as soon as the parent
    is gone (killed): an orphan would compute on and then print a BrokenPipeError."""
    prepare_worker(cache)

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="hypoid-jax-parent-watch").start()


def _remote_chunk(task: dict, cache: bool) -> dict:
    """A chunk as a Dask task (set-up only in processes other than the client's)."""
    if tuple(task["client"]) != (socket.gethostname(), os.getpid()):
        prepare_worker(cache)
    return solve_chunk(task)


@contextlib.contextmanager
def _worker_environment():
    """Environment inherited by spawned workers (restored afterwards in this process)."""
    saved = {k: os.environ.get(k) for k in [*_WORKER_ENV, "XLA_FLAGS"]}
    os.environ.update({k: os.environ.get(k, v) for k, v in _WORKER_ENV.items()})
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = f"{_XLA_ONE_THREAD} {flags}".strip()
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# -- executors: each yields chunk results as they finish ----------------------------------


def _in_process(tasks):
    for task in tasks:
        yield solve_chunk(task)


@contextlib.contextmanager
def _caller_script_hidden():
    """While workers start: spawn would have each of them re-run the caller's script (as
    ``__mp_main__``), and a script without an ``if __name__ == "__main__":`` guard would
    start the study again in every worker, which dies and is replaced, forever. The
    workers need nothing from that script (their tasks are this package's functions and
    arrays), so multiprocessing is shown a main module without a file or spec."""
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if k in vars(main)}
    try:
        for k in saved:
            setattr(main, k, None) if k == "__spec__" else delattr(main, k)
        yield
    finally:
        for k, v in saved.items():
            setattr(main, k, v)


def _not_in_a_starting_worker() -> None:
    import multiprocessing

    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise RuntimeError(
            "run_study was called while a worker process was importing your script: put"
            ' the study under `if __name__ == "__main__":`, or use workers=1'
        )


def _local_pool(tasks, workers: int, cache: bool):
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with _worker_environment(), _caller_script_hidden():
        pool = ctx.Pool(workers, initializer=_pool_worker, initargs=(cache, os.getpid()))
    try:
        yield from pool.imap_unordered(solve_chunk, tasks)
        pool.close()
        pool.join()
    finally:
        pool.terminate()


def _dask(tasks, scheduler, cache: bool):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ImportError(
            "running a study on a Dask cluster needs dask.distributed:"
            ' pip install "hypoid_jax[dask]"'
        ) from None
    own = not isinstance(scheduler, Client)
    client = Client(scheduler, set_as_default=False) if own else scheduler
    try:
        futures = [
            client.submit(_remote_chunk, t, cache, pure=False, key=f"hypoid-chunk-{t['index']}")
            for t in tasks
        ]
        try:
            for future in as_completed(futures, loop=client.loop):
                yield future.result()
        finally:
            client.cancel(futures)
    finally:
        if own:
            client.close()


# -- the run -----------------------------------------------------------------------------


def run_study(
    study: Study,
    out: str | os.PathLike,
    *,
    workers: int = DEFAULT_WORKERS,
    scheduler=None,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool = True,
    on_chunk: Callable[[dict], None] | None = None,
    cache: bool = True,
):
    """Compute every curve of a study into the directory `out` (resuming if it holds some).

    Args:
        study: the definition.
        out: the directory (created); layout in hypoid_jax.study._store. If it holds chunks
            of the same study (same sets, range, settings and chunk size), only the missing
            chunks are computed; files of another study there are an error.
        workers: 1 computes in this process (reusing its compiled functions); N ≥ 2 uses N
            spawned worker processes (one XLA thread each). Ignored with a scheduler.
        scheduler: a Dask scheduler address ("tcp://host:port") or a distributed.Client:
            each chunk becomes one task on that cluster.
        chunk_size: parameter sets per vmapped call (every chunk is padded to this size).
        progress: a tqdm bar over chunks on stderr.
        on_chunk: called after each chunk's files are written, with {"index", "sets",
            "done", "total", "seconds"}; an exception raised there stops the run (what is
            written stays, and a rerun resumes).
        cache: workers use JAX's persistent compilation cache (as the CLI does).

    Returns:
        A StudyResult over `out`.

    Raises:
        StudyError: bad arguments, or `out` holds another study.
    """
    from ._result import StudyResult

    _not_in_a_starting_worker()
    if not isinstance(study, Study):
        raise TypeError(f"run_study needs a Study, got {type(study).__name__}")
    for name, value in (("workers", workers), ("chunk_size", chunk_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise StudyError(None, f"{name} must be an integer >= 1, got {value!r}")
    out = Path(out)
    key = fingerprint(study, chunk_size)
    chunks = _chunks(len(study), chunk_size)
    _claim(out, study, key, chunk_size, len(chunks))
    done = done_chunks(out, key)
    tasks = (_task(study, k, sets, chunk_size) for k, sets in enumerate(chunks) if k not in done)
    todo = len(chunks) - len(done)
    if scheduler is not None:
        results = _dask(list(tasks), scheduler, cache)
    elif workers == 1 or todo <= 1:
        results = _in_process(tasks)
    else:
        results = _local_pool(tasks, min(workers, todo), cache)
    bar = _bar(progress, len(chunks), len(done), len(study))
    try:
        for result in results:
            write_chunk(out, result, key)
            done.add(result["index"])
            failed = sum(not row["ok"] for row in result["summary"])
            if bar is not None:
                bar.set_postfix_str(f"last chunk {result['seconds']:.1f} s, {failed} failed")
                bar.update(1)
            if on_chunk is not None:
                on_chunk(
                    {
                        "index": result["index"],
                        "sets": result["sets"],
                        "done": len(done),
                        "total": len(chunks),
                        "seconds": result["seconds"],
                    }
                )
    finally:
        if bar is not None:
            bar.close()
        with contextlib.suppress(Exception):
            results.close()
    attrs = {
        "w_min": float(study.w_min),
        "w_max": float(study.w_max),
        "n_periods": int(study.n_periods),
        "physical": int(study.physical),
        "parameters": list(study.keys),
    }
    assemble(out, study.sets, len(chunks), attrs)
    _status(out, "complete")
    return StudyResult(out, study)


def _bar(enabled: bool, total: int, initial: int, n_sets: int):
    if not enabled:
        return None
    from ..continuation import progress_bar

    return progress_bar(
        total=total,
        initial=initial,
        unit="chunk",
        desc=f"study ({n_sets} sets; the first chunk compiles)",
    )


def _claim(out: Path, study: Study, key: str, chunk_size: int, n_chunks: int) -> None:
    """Write study.json and sets.csv, or check that `out` holds this very study."""
    meta = out / "study.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except ValueError:
            old = {}
        if old.get("fingerprint") == key:
            for stale in [*out.glob(".*.tmp"), *out.glob("chunks/.*.tmp")]:
                stale.unlink(missing_ok=True)  # left by a killed run
            return
        was = old.get("chunk_size")
        hint = f" (it was run with chunk_size={was})" if was and was != chunk_size else ""
        raise StudyError(
            None,
            f"{out} holds another study or other settings{hint}; choose another"
            " directory or delete it",
        )
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "fingerprint": key,
        "format": FORMAT,
        "status": "running",
        "chunk_size": chunk_size,
        "n_sets": len(study),
        "n_chunks": n_chunks,
        "definition": study.definition(),
    }
    sets = study.sets
    from ._store import atomic_write

    atomic_write(out / "sets.csv", lambda f: sets.to_csv(f, index=False))
    write_json(meta, record)


def _status(out: Path, status: str) -> None:
    meta = out / "study.json"
    record = json.loads(meta.read_text())
    record["status"] = status
    write_json(meta, record)
