"""What every study script shares: its command line (``--quick``, ``--out``, ``--quiet``), its
output folder, the CSV and PNG files it writes, and the few numbers it prints.

A study is a function ``run(study: Study) -> None``; :func:`main` wraps it into a command, so
that ``python -m studies.NAME`` and ``clearance-hbm study NAME`` behave the same. Every study
ends with ``summary.json`` in its folder: the numbers it reported, its notes (inferred
parameters, differences from the paper) and the files it wrote.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from clearance_hbm.results_io import plain
from formulation.errors import InputError

#: where a study writes when no --out is given (one sub-folder per study)
DEFAULT_ROOT = Path("studies_out")


@dataclass(frozen=True)
class StudyOptions:
    """quick : the reduced version (fewer frequencies and harmonics) that the test suite runs.
    out : output folder (default ``studies_out/NAME``). quiet : no progress on stderr.
    check : re-run a study's recorded result from scratch instead of searching for it (the
    studies that have such a mode say so; the others ignore it)."""

    quick: bool = False
    out: Path | None = None
    quiet: bool = False
    check: bool = False


class Study:
    """Output folder, progress, reported numbers and notes of one study run."""

    def __init__(self, name: str, title: str, options: StudyOptions = StudyOptions()) -> None:
        if not isinstance(options, StudyOptions):
            raise InputError("options must be a StudyOptions")
        self.name = name
        self.title = title
        self.options = options
        self.quick = options.quick
        self.out = Path(options.out) if options.out is not None else DEFAULT_ROOT / name
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the output folder {self.out}: {exc.strerror}") \
                from None
        self.numbers: dict[str, Any] = {}
        self.notes: list[str] = []
        self.files: list[Path] = []
        self.parameters: dict[str, Any] = {}
        self._clock = time.perf_counter()
        self._tty = sys.stderr.isatty()
        self._last = 0.0
        self.say(f"{title}{' (quick version)' if self.quick else ''}")

    # -- printing ------------------------------------------------------------------------------
    def say(self, text: str) -> None:
        """A line on stdout (tables, say), unless quiet."""
        if not self.options.quiet:
            print(text, flush=True)

    def log(self, text: str, every: float = 0.0) -> None:
        """A progress line on stderr (rate-limited to one per ``every`` seconds if given)."""
        now = time.monotonic()
        if self.options.quiet or (every and now - self._last < every):
            return
        self._last = now
        elapsed = time.perf_counter() - self._clock
        print(f"  [{self.name} {elapsed:6.1f} s] {text}", file=sys.stderr, flush=True)

    def note(self, text: str) -> None:
        """A sentence the reader must see (inferred parameters, differences from the paper)."""
        self.notes.append(text)
        self.say(f"  note: {text}")

    def report(self, key: str, value: Any, text: str | None = None) -> Any:
        """One of the numbers that matter: printed, and saved in summary.json under ``key``."""
        self.numbers[key] = _plain(value)
        self.say(f"  {text if text is not None else key}: {_show(value)}")
        return value

    def describe(self, label: str, parameters: Mapping[str, Any], inferred: bool,
                 why: str = "Table 3 is missing; see ../shared/reference/cases.md") -> None:
        """Record a parameter set; say when it is our reading of the text (cases.md) or an
        assumption, and ``why``."""
        self.parameters[label] = {**{k: _plain(v) for k, v in parameters.items()},
                                  "inferred": bool(inferred),
                                  **({"why_inferred": why} if inferred else {})}
        shown = ", ".join(f"{k} {_show(v)}" for k, v in parameters.items())
        self.say(f"  parameters ({label}): {shown}"
                    + (f" [INFERRED: {why}]" if inferred else " [stated in the paper]"))

    # -- files ---------------------------------------------------------------------------------
    def path(self, name: str) -> Path:
        return self.out / name

    def write_csv(self, name: str, columns: Mapping[str, Sequence[Any]]) -> Path:
        """Columns of equal length as one CSV file with a header row."""
        lengths = {len(v) for v in columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"{name}: columns of unequal length {sorted(lengths)}")
        path = self.path(name)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(columns))
            for row in zip(*columns.values()):
                w.writerow([_cell(v) for v in row])
        self.files.append(path)
        return path

    def save_figure(self, fig, name: str) -> Path:
        """Write a matplotlib figure as PNG in the study's folder and close it."""
        import matplotlib.pyplot as plt

        path = self.path(name)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        self.files.append(path)
        return path

    def save_response(self, response, name: str) -> Path:
        """A whole frequency response (branches.csv + response.json, reloadable) in a
        sub-folder, for readers who want more than the study's own CSV."""
        from clearance_hbm.results_io import save_response

        folder = self.path(name)
        self.files.extend(save_response(response, folder))
        return folder

    def finish(self) -> dict[str, Any]:
        elapsed = time.perf_counter() - self._clock
        summary = {"study": self.name, "title": self.title, "quick": self.quick,
                   "elapsed_s": round(elapsed, 2), "parameters": self.parameters,
                   "numbers": self.numbers, "notes": self.notes,
                   "files": [str(f) for f in self.files]}
        path = self.path("summary.json")
        path.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        self.say(f"  written to {self.out}/ ({len(self.files) + 1} files) in {elapsed:.1f} s")
        return summary


def _plain(value: Any) -> Any:
    """JSON-safe copy; an infinity is kept as text (an infinite crossover frequency is a
    result)."""
    return plain(value, infinity_as_text=True)


def _show(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {_show(v)}" for k, v in value.items()) + "}"
    return str(value)


def _cell(value: Any) -> Any:
    """CSV text: floats exact (repr), infinities as inf / -inf, NaN and None empty."""
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return ""
        return repr(float(value)) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if value is None:
        return ""
    return value


def parser(name: str, title: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"clearance-hbm study {name}", description=title)
    p.add_argument("--quick", action="store_true",
                   help="reduced version (fewer frequencies / harmonics; what the tests run)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default {DEFAULT_ROOT}/{name})")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--check", action="store_true",
                   help="re-run the study's recorded result from scratch (where it has one)")
    return p


def run_study(run: Callable[[Study], None], name: str, title: str,
              options: StudyOptions = StudyOptions()) -> dict[str, Any]:
    """Run one study function and return its summary (what summary.json holds)."""
    study = Study(name, title, options)
    with warnings.catch_warnings():
        # the AFT sample-count advice is for users choosing N; studies choose it on purpose
        warnings.filterwarnings("ignore", message=".*recommended.*")
        run(study)
    return study.finish()


def run_module(module, quick: bool = False, out: Path | None = None,
               quiet: bool = True, check: bool = False) -> dict[str, Any]:
    """Run the study of a studies module (its ``run``, ``NAME`` and ``TITLE``): the call the
    command line and the tests share."""
    return run_study(module.run, module.NAME, module.TITLE,
                     StudyOptions(quick, out, quiet, check))


def main(run: Callable[[Study], None], name: str, title: str,
         argv: Sequence[str] | None = None) -> int:
    """Command-line entry of one study: exit 0 done, 2 bad input, 3 internal error."""
    try:
        args = parser(name, title).parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        run_study(run, name, title, StudyOptions(args.quick, args.out, args.quiet, args.check))
    except InputError as exc:
        print(f"study {name}: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        if os.environ.get("CLEARANCE_HBM_DEBUG"):
            raise
        print(f"study {name}: internal error ({type(exc).__name__}): {exc} "
              "(set CLEARANCE_HBM_DEBUG=1 for the traceback)", file=sys.stderr)
        return 3
    return 0
