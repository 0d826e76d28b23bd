"""XLA's CPU option for small while loops, set before JAX starts its backend.

The period map is nested while loops of small scalar work (Runge–Kutta steps on [X, X'] and
its tangents). XLA's CPU runtime runs each fused kernel of a loop body as a separate task,
~100–200 ns apiece and ~100 per step, unless the loop touches fewer bytes than
`xla_cpu_small_while_loop_byte_threshold` (default 1 KiB): such a loop is compiled into one
function. The integration loops touch a few KiB, so the default misses them; with the
threshold at 1 MB a measured evaluation at ω̄ 0.7 took 0.53 ms instead of 1.15 ms and the
reference curve 0.21 s instead of 0.55 s (benchmarks/bench_frc.py, same machine). Loops
that call library routines (LAPACK) are never merged, whatever the threshold.

XLA reads the option once, when JAX starts its backend, so it is put into XLA_FLAGS when the
package is imported. A threshold the user set in XLA_FLAGS is left alone (setting it to
1024 restores XLA's default); other backends ignore the option.
"""

import os
import warnings

OPTION = "xla_cpu_small_while_loop_byte_threshold"
THRESHOLD = 1_000_000
_EXTRA = "--xla_backend_extra_options="


def with_small_loop_threshold(flags: str, threshold: int = THRESHOLD) -> str:
    """XLA_FLAGS with the small-loop threshold added (unchanged if it names one already).

    `xla_backend_extra_options` is one flag holding a comma-separated map: the option joins
    an existing one rather than adding a second flag, which would replace the first.
    """
    if OPTION in flags:
        return flags
    entry = f"{OPTION}={threshold}"
    words = flags.split()
    for i, word in enumerate(words):
        if word.startswith(_EXTRA):
            words[i] = f"{word},{entry}" if word != _EXTRA else word + entry
            return " ".join(words)
    return " ".join(words + [_EXTRA + entry])


def apply() -> bool:
    """Put the option into XLA_FLAGS if the backend has not started; True if it is in effect.

    If JAX already ran something in this process, the option cannot take effect: a warning
    says how to get it (import hypoid_jax first), and XLA_FLAGS is left as it is.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if OPTION in flags:
        return True
    if _backend_started():
        warnings.warn(
            "JAX started before hypoid_jax was imported, so XLA runs the integration loops"
            " kernel by kernel (about 2x slower on CPU). Import hypoid_jax before running"
            f" any JAX computation, or set XLA_FLAGS={_EXTRA}{OPTION}={THRESHOLD}.",
            stacklevel=3,
        )
        return False
    os.environ["XLA_FLAGS"] = with_small_loop_threshold(flags)
    return True


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # a private module: if it moved, assume the backend has not started
        return False
    return bool(getattr(xla_bridge, "backends_are_initialized", lambda: False)())
