"""XLA CPU options for the package's small loops, set before JAX starts its backend.

The period map is nested while loops of small scalar work (Runge–Kutta steps on [X, X'] and
its tangents), which XLA's CPU defaults serve badly in two ways (measured on the reference
curve, benchmarks/bench_frc.py and a fresh-process `frequency_response`, same machine):

- Run time. XLA's CPU runtime runs each fused kernel of a loop body as a separate task,
  ~100–200 ns apiece and ~100 per step, unless the loop touches fewer bytes than
  `xla_cpu_small_while_loop_byte_threshold` (default 1 KiB): such a loop is compiled into
  one function. The integration loops touch a few KiB; with the threshold at 1 MB a measured
  evaluation at ω̄ 0.7 took 0.53 ms instead of 1.15 ms and the curve 0.21 s instead of
  0.55 s. (Loops that call library routines, LAPACK, are never merged.)
- Compile time. The MLIR fusion emitters (`xla_cpu_use_fusion_emitters`) compile the ~200
  small fusions of the continuation loop more slowly than the classic emitter, which gives
  the same run time: the first `frequency_response` in a fresh process took 13.0–14.0 s
  instead of 16.7–18.5 s with them off.

XLA reads these once, when JAX starts its backend, so they are put into XLA_FLAGS when the
package is imported. Any of them that the user set in XLA_FLAGS is left alone (e.g.
`--xla_cpu_use_fusion_emitters=true` restores XLA's default); other backends ignore them.
"""

import os
import warnings

# Flags of their own, and entries of the one map flag --xla_backend_extra_options.
FLAGS = {"xla_cpu_use_fusion_emitters": "false"}
EXTRA_OPTIONS = {"xla_cpu_small_while_loop_byte_threshold": "1000000"}
_EXTRA = "--xla_backend_extra_options="


def with_options(flags: str) -> str:
    """XLA_FLAGS with the package's options added, except those it names already.

    They go first: XLA stops reading XLA_FLAGS at the first word that does not start with
    "--", so options after a stray word would be silently dropped.
    `xla_backend_extra_options` is one flag holding a comma-separated map: its entries join
    an existing one (moved to the front) rather than adding a second flag, which would
    replace the first.
    """
    words = flags.split()
    own = [f"--{name}={value}" for name, value in FLAGS.items() if name not in flags]
    entries = ",".join(f"{k}={v}" for k, v in EXTRA_OPTIONS.items() if k not in flags)
    if entries:
        extra = next((word for word in words if word.startswith(_EXTRA)), None)
        if extra is None:
            own.append(_EXTRA + entries)
        else:
            words.remove(extra)
            own.append(f"{extra},{entries}" if extra != _EXTRA else extra + entries)
    return " ".join(own + words)


def apply() -> bool:
    """Put the options into XLA_FLAGS if the backend has not started; True if they are in.

    If JAX already ran something in this process they cannot take effect: a warning says
    how to get them (import hypoid_jax first), and XLA_FLAGS is left as it is.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    full = with_options(flags)
    if full == " ".join(flags.split()):
        return True
    if _backend_started():
        import jax

        if jax.default_backend() != "cpu":  # the options concern the CPU backend only
            return False
        warnings.warn(
            "JAX started before hypoid_jax was imported, so XLA runs the integration loops"
            " kernel by kernel (about 2x slower on CPU) and compiles them more slowly."
            " Import hypoid_jax before running any JAX computation, or start Python with"
            f" XLA_FLAGS='{with_options('')}'.",
            stacklevel=3,
        )
        return False
    os.environ["XLA_FLAGS"] = full
    return True


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # a private module: if it moved, assume the backend has not started
        return False
    return bool(getattr(xla_bridge, "backends_are_initialized", lambda: False)())
