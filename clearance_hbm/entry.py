"""The console entry point: a Ctrl-C while the numerical libraries are still being imported is
an interrupt like any other (one line, exit 130), not a traceback."""

from __future__ import annotations

import sys


def main() -> int:
    try:
        from clearance_hbm.cli import main as cli_main

        return cli_main()  # interrupts inside a command are its own (one line, exit 130)
    except KeyboardInterrupt:
        print("clearance-hbm: interrupted", file=sys.stderr)
        return 130
