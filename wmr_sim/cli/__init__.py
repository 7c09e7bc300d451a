"""The `wmr` command: `args` (every option; ``wmr --help`` imports nothing heavy) and `main` (one function per
command). Nothing imports it but ``python -m wmr_sim`` and the console script."""
