"""The XLA small-loop option: how it joins the user's XLA_FLAGS, and that it is in effect."""

import os

import jax
import jax.numpy as jnp

from hypoid_jax import _xla_options as xo

ENTRY = f"{xo.OPTION}={xo.THRESHOLD}"


def test_the_option_joins_existing_flags():
    assert xo.with_small_loop_threshold("") == f"--xla_backend_extra_options={ENTRY}"
    assert (
        xo.with_small_loop_threshold("--xla_force_host_platform_device_count=2")
        == f"--xla_force_host_platform_device_count=2 --xla_backend_extra_options={ENTRY}"
    )
    # one map flag: a second --xla_backend_extra_options would replace the user's entries
    assert (
        xo.with_small_loop_threshold("--xla_backend_extra_options=a=1 --other=3")
        == f"--xla_backend_extra_options=a=1,{ENTRY} --other=3"
    )
    assert xo.with_small_loop_threshold("--xla_backend_extra_options=") == (
        f"--xla_backend_extra_options={ENTRY}"
    )


def test_a_threshold_the_user_set_is_kept():
    mine = f"--xla_backend_extra_options={xo.OPTION}=1024"
    assert xo.with_small_loop_threshold(mine) == mine


def test_the_option_is_in_this_process_and_xla_accepts_it():
    # imported before the backend started (conftest imports jax but computes nothing)
    assert xo.OPTION in os.environ["XLA_FLAGS"]

    def count_down(n):
        return jax.lax.while_loop(lambda c: c[0] > 0, lambda c: (c[0] - 1, c[1] + c[0]), (n, 0))

    assert int(jax.jit(count_down)(jnp.asarray(10))[1]) == 55
    assert xo.apply()  # already in effect: nothing to do, no warning
