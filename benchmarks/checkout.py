"""Running a benchmark's script on a checkout: the one way the benchmarks time this tree
against another (a previous main) in the same run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

#: the root of this tree
HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_in(root: str, script: str, *args: object) -> dict:
    """``python -c script args`` in a fresh process on the checkout ``root`` (its packages
    first on the path, run from its root); the JSON of the script's last line of output."""
    out = subprocess.run([sys.executable, "-c", script, *map(str, args)], cwd=root,
                         env={**os.environ, "PYTHONPATH": root}, capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"{root} {args}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])
