"""The ``marl-search`` console script: installs the Ctrl-C handling before the library loads.

Importing marl_spec (numpy, scipy, networkx, ...) takes a second or more; a Ctrl-C in that time
would otherwise end in Python's KeyboardInterrupt traceback instead of the command line's one
line and exit code 130 (see ``marl_spec.cli_support``).
"""

from __future__ import annotations

import sys


def main() -> int:
    """Entry point of ``marl-search``."""
    try:
        from marl_spec.cli import main as cli_main
    except KeyboardInterrupt:
        print("marl-search: interrupted (SIGINT)", file=sys.stderr)
        return 130
    return cli_main()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
