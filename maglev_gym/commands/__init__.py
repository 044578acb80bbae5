"""Subcommands of ``maglev-bench``. Each module defines ``HELP``, ``configure(parser)`` and
``run(args) -> int``; heavy imports (torch, SB3) stay inside ``run``."""
