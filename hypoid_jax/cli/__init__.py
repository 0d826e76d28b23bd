"""The command-line wing: ``hypoid-jax <command> [options]``.

One module per subcommand (orbit, frc, sensitivity, study, diagram), the helpers they share
(`_common`), and the entry point (`_main`). It is the top of the house: every other wing
may be used here, and nothing imports it.
"""

from ._main import main
