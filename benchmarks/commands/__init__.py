"""The `stsf` commands: one module per command, each the command-line wiring of library code.

A command module parses its arguments (`add_command(subparsers)` adds its parser through
`common.parser_for`), calls the library (instances, harness, plots, the hub), and turns the
library's errors (`InputError`, `ParameterError`, the registry's) into one-line usage errors
that name the flags, and its outcome into an exit code. `catalog.COMMANDS` lists every command
with its module and its help line, so that `stsf` imports only the module of the command it
runs (`stsf --help` imports none of them). A new command is a module here and a line in
`catalog.COMMANDS`; `common.py` holds what the modules share.
"""
