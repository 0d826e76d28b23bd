"""The XLA CPU options: how they join the user's XLA_FLAGS, and that they are in effect."""

import os

import jax
import jax.numpy as jnp

from hypoid_jax.engine import _xla_options as xo

OWN = " ".join(f"--{k}={v}" for k, v in xo.FLAGS.items())
ENTRIES = ",".join(f"{k}={v}" for k, v in xo.EXTRA_OPTIONS.items())


def test_the_options_join_existing_flags():
    assert xo.with_options("") == f"{OWN} --xla_backend_extra_options={ENTRIES}"
    assert xo.with_options("--xla_force_host_platform_device_count=2") == (
        f"{OWN} --xla_backend_extra_options={ENTRIES} --xla_force_host_platform_device_count=2"
    )
    # one map flag: a second --xla_backend_extra_options would replace the user's entries
    assert xo.with_options("--other=3 --xla_backend_extra_options=a=1") == (
        f"{OWN} --xla_backend_extra_options=a=1,{ENTRIES} --other=3"
    )
    assert xo.with_options("--xla_backend_extra_options=") == (
        f"{OWN} --xla_backend_extra_options={ENTRIES}"
    )


def test_the_options_come_before_a_stray_word():
    # XLA stops reading XLA_FLAGS at a word without "--": what follows it is dropped (the
    # study workers lost the options this way until 2026-12-25)
    joined = xo.with_options("--a=1 stray --b=2").split()
    assert joined.index("stray") == len(joined) - 2
    assert all(word.startswith("--") for word in joined[: joined.index("stray")])
    assert len(joined) == 3 + len(xo.FLAGS) + 1  # the user's 3 words, ours, the extra map


def test_options_the_user_set_are_kept():
    mine = (
        "--xla_cpu_use_fusion_emitters=true"
        " --xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1024"
    )
    assert xo.with_options(mine) == mine
    assert xo.with_options(xo.with_options("--a=1")) == xo.with_options("--a=1")


def test_the_options_are_in_this_process_and_xla_accepts_them():
    # imported before the backend started (conftest imports jax but computes nothing)
    assert xo.with_options(os.environ["XLA_FLAGS"]) == " ".join(os.environ["XLA_FLAGS"].split())

    def count_down(n):
        return jax.lax.while_loop(lambda c: c[0] > 0, lambda c: (c[0] - 1, c[1] + c[0]), (n, 0))

    assert int(jax.jit(count_down)(jnp.asarray(10))[1]) == 55
    assert xo.apply()  # already in effect: nothing to do, no warning
