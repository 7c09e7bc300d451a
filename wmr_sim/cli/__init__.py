"""The `wmr` command: `args` (every option) and `main` (parses them; ``wmr --help`` imports nothing heavy), then
`dispatch` (runs the command, turns its end into an exit status), `commands` (one function per command,
`COMMANDS`), `guards` (run directories, --resume and --checkpoint, the clean failure `Fail`) and `options` (the
commands' own option checks). Nothing imports it but ``python -m wmr_sim`` and the console script."""
