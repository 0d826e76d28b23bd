"""Result codes carried through every jitted computation (never exceptions inside loops)."""

import equinox as eqx


class RESULTS(eqx.Enumeration):
    successful = "successful"
    ode_failed = "the ODE integration failed (step limit reached or non-finite state)"
    too_many_switches = "more contact switches in one call than the segment capacity"
    newton_failed = "Newton did not converge on the periodic orbit"
    nonfinite = "non-finite values appeared"
    step_too_small = "continuation step fell below the minimum after repeated failures"
    capacity_reached = "the branch buffer is full"


def result_message(code: int) -> str:
    """The message of a RESULTS code given as a plain integer (e.g. read back from a file
    or an exported function's outputs)."""
    for name in RESULTS._name_to_item:
        item = getattr(RESULTS, name)
        if int(item._value) == int(code):
            return RESULTS[item]
    raise ValueError(f"not a RESULTS code: {code!r}")
