"""The command line ``maglev-bench``: one thin module per subcommand.

Each subcommand module defines ``HELP``, ``configure(parser)`` and ``run(args) -> int``: it
parses, calls one library function and writes through one renderer. Heavy imports (torch, SB3)
stay inside ``run``. ``main`` dispatches and turns user-input errors (``UserInputError``) into
one line with exit code 2; any other exception is a bug and shows its traceback (exit 1).

May import every layer of ``maglev_gym``; ``agents`` only through ``evaluation.agent_spec``.
"""
