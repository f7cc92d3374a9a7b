"""Everything a person runs: the ``gripdrive`` command and its subcommands, the run, its wiring, logs,
figures and experiments. Imports the core and the pretenders; nothing below imports it."""
