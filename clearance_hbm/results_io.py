"""Saving and loading frequency-response results (:class:`clearance_hbm.branch.FrequencyResponse`).

A result directory holds two files:

``branches.csv``
    One row per branch point, for spreadsheets and plotting tools. Columns, in this order::

        branch, q, omega, Omega, [NAME,] mean, max, min, rms, p2p, regime, stable,
        max_abs_multiplier, iterations, residual,
        mu1_re, mu1_im, ..., mu{2n}_re, mu{2n}_im,      (Floquet multipliers; empty if not computed)
        c0, c1, s1, ..., cH, sH                         (one degree of freedom), or
        dof0_c0, ..., dof0_sH, dof1_c0, ...             (several; K the 0-based coordinate index)

    NAME (a curve in a model parameter, ``clearance-hbm curve --vary NAME``) is the value of the
    continued parameter at the point; omega is then the curve's fixed frequency.
    omega is in rad/s, Omega = omega / w_r with w_r the model's reference frequency; mean ... p2p
    and regime are of the primary response (the first clearance's relative displacement);
    stable is ``true``, ``false`` or empty (not computed). The coefficients are those of the base
    frequency omega/q (:mod:`formulation.fourier`); a branch with fewer harmonics than the widest
    one leaves the remaining cells empty.

``response.json``
    The format version, the model (:func:`formulation.model_io.model_to_dict`), its reference
    frequency, the settings, options and message of the computation, per branch its metadata
    (index, q, settings, parent, origin, message, evaluations, number of points and of special
    points) and all special points (:meth:`SpecialPoint.as_dict`).

Floats are written by ``repr`` (the shortest string that reads back to the same double), so a
reload is bit-for-bit exact. Options are stored in their JSON form: numbers, strings, lists and
dicts come back as they were; tuples come back as lists and dataclasses as dicts.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from formulation import fourier
from formulation.errors import InputError
from formulation.model_io import model_from_dict, model_to_dict
from formulation.residual import HBSettings

from .branch import Branch, BranchPoint, FrequencyResponse, SpecialPoint

FORMAT = "clearance-hbm frequency response"
VERSION = 1
CSV_NAME = "branches.csv"
JSON_NAME = "response.json"
#: the leading columns of ``branches.csv``, in order
BASE_COLUMNS = ("branch", "q", "omega", "Omega", "mean", "max", "min", "rms", "p2p", "regime",
                "stable", "max_abs_multiplier", "iterations", "residual")
SUMMARY_COLUMNS = ("mean", "max", "min", "rms", "p2p")


# -- column names -------------------------------------------------------------------------------
def base_columns(vary: str = "omega") -> list[str]:
    """The leading columns; a parameter curve has a column named after its parameter after
    Omega."""
    cols = list(BASE_COLUMNS)
    if vary != "omega":
        cols.insert(cols.index("Omega") + 1, vary)
    return cols


def multiplier_columns(count: int) -> list[str]:
    """mu1_re, mu1_im, ..., for ``count`` multipliers."""
    return [f"mu{k}_{part}" for k in range(1, count + 1) for part in ("re", "im")]


def coefficient_columns(ndof: int, harmonics: int) -> list[str]:
    """c0, c1, s1, ... for one coordinate; dofK_c0, ... for several."""
    names = fourier.labels(harmonics)
    if ndof == 1:
        return names
    return [f"dof{k}_{n}" for k in range(ndof) for n in names]


def _num(x: float) -> str:
    """Full-precision text of a float (repr of the Python float, so numpy scalars too)."""
    return repr(float(x))


def _settings_dict(s: HBSettings) -> dict[str, Any]:
    return {"harmonics": s.harmonics, "samples": s.samples, "subharmonic": s.subharmonic,
            "kink_correction": s.kink_correction}


def _jsonable(value: Any) -> Any:
    """json.dumps fallback for the options dict: numpy values, dataclasses, paths, sets."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value, key=repr)
    if isinstance(value, complex):
        return [value.real, value.imag]
    raise TypeError(f"option value {value!r} of type {type(value).__name__} cannot be saved")


def plain(value: Any, infinity_as_text: bool = False) -> Any:
    """A JSON-safe copy of ``value``: numpy scalars and arrays to Python, mappings with string
    keys, NaN to None; an infinity to None, or with ``infinity_as_text`` to "inf" / "-inf"
    (where an infinite number is a result, as a crossover frequency can be)."""
    if isinstance(value, Mapping):
        return {str(k): plain(v, infinity_as_text) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v, infinity_as_text) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if math.isfinite(value):
            return float(value)
        if math.isnan(value) or not infinity_as_text:
            return None
        return "inf" if value > 0 else "-inf"
    return value


# -- saving -------------------------------------------------------------------------------------
def save_response(response: FrequencyResponse, directory: str | Path) -> list[Path]:
    """Write ``branches.csv`` and ``response.json`` into ``directory`` (created if needed).

    Returns the two paths. See the module docstring for the layout.
    """
    if not isinstance(response, FrequencyResponse):
        raise InputError(f"response must be a FrequencyResponse (got {type(response).__name__})")
    directory = Path(directory)
    w_r = response.reference_frequency
    ndof = max([response.model.ndof] + [b.model.ndof for b in response.branches])
    harmonics = max([response.settings.harmonics]
                    + [b.settings.harmonics for b in response.branches])
    n_mu = max([2 * ndof] + [len(p.multipliers) for b in response.branches for p in b.points
                             if p.multipliers is not None])
    mu_cols = multiplier_columns(n_mu)
    coef_cols = coefficient_columns(ndof, harmonics)
    header = base_columns(response.vary) + mu_cols + coef_cols

    meta = {
        "format": FORMAT,
        "version": VERSION,
        "model": model_to_dict(response.model),
        "reference_frequency": w_r,
        "settings": _settings_dict(response.settings),
        "options": response.options,
        "vary": response.vary,
        "status": response.status,
        "status_reason": response.status_reason,
        "message": response.message,
        "columns": header,
        "branches": [_branch_meta(b, response) for b in response.branches],
        "special_points": [s.as_dict(w_r) for b in response.branches for s in b.special],
    }
    try:  # before anything is written, so that a bad option leaves no half-written directory
        text = json.dumps(meta, indent=1, default=_jsonable) + "\n"
    except TypeError as exc:
        raise InputError(f"response cannot be saved: {exc}") from None
    directory.mkdir(parents=True, exist_ok=True)
    csv_path = directory / CSV_NAME
    with csv_path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for b in response.branches:
            for row in _branch_rows(b, w_r, n_mu, ndof, harmonics, response.vary != "omega"):
                writer.writerow(row)

    json_path = directory / JSON_NAME
    json_path.write_text(text)
    return [csv_path, json_path]


def _branch_meta(b: Branch, response: FrequencyResponse) -> dict[str, Any]:
    out: dict[str, Any] = {
        "index": b.index, "q": b.q, "settings": _settings_dict(b.settings),
        "parent": b.parent, "origin": b.origin, "message": b.message,
        "evaluations": b.evaluations, "points": len(b.points), "special_points": len(b.special),
        "rejoin": None if b.rejoin is None else [float(v) for v in b.rejoin],
        "status": b.status,
    }
    if b.model != response.model:
        # a branch continued on a changed model (rare) keeps its own
        out["model"] = model_to_dict(b.model)
    return out


def _branch_rows(b: Branch, w_r: float, n_mu: int, ndof: int, harmonics: int,
                 parameter: bool) -> Iterable[list[str]]:
    if not b.points:
        return
    b.invalidate()  # summaries from the points as they are now
    columns = {name: b.column(name) for name in SUMMARY_COLUMNS}
    size = fourier.size(harmonics)
    for i, pt in enumerate(b.points):
        regime = b.solution(i).regime()
        row = [str(b.index), str(b.q), _num(pt.omega), _num(pt.omega / w_r)]
        if parameter:
            row.append(_num(pt.parameter))
        row += [_num(columns[name][i]) for name in SUMMARY_COLUMNS]
        row += ["" if regime is None else regime.regime,
                "" if pt.stable is None else ("true" if pt.stable else "false")]
        mu = None if pt.multipliers is None else np.asarray(pt.multipliers, dtype=complex)
        row.append("" if mu is None or mu.size == 0 else _num(np.max(np.abs(mu))))
        row += [str(int(pt.iterations)), _num(pt.residual)]
        cells = [""] * (2 * n_mu)
        if mu is not None:
            for k, m in enumerate(mu):
                cells[2 * k], cells[2 * k + 1] = _num(m.real), _num(m.imag)
        row += cells
        coef = np.asarray(pt.coefficients, dtype=float).reshape(b.model.ndof, -1)
        grid = [[""] * size for _ in range(ndof)]
        for k in range(coef.shape[0]):
            grid[k][: coef.shape[1]] = [_num(v) for v in coef[k]]
        row += [cell for dof in grid for cell in dof]
        yield row


# -- loading ------------------------------------------------------------------------------------
def load_response(directory: str | Path) -> FrequencyResponse:
    """Read a directory written by :func:`save_response` back into a FrequencyResponse.

    Raises InputError naming the file and the problem for a missing or garbled directory or a
    different format version.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise InputError(f"{directory} is a file, not a results folder (the folder written by "
                         "clearance-hbm frf --out)")
    if not directory.is_dir():
        raise InputError(f"results directory {directory} does not exist")
    json_path, csv_path = directory / JSON_NAME, directory / CSV_NAME
    for path in (json_path, csv_path):
        if not path.is_file():
            raise InputError(f"results directory {directory} has no {path.name}")
    try:
        meta = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{json_path} cannot be read as JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(f"{json_path} is not a saved frequency response "
                         f"(format {meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("version") != VERSION:
        raise InputError(f"{json_path} has format version {meta.get('version')!r}; this "
                         f"program reads version {VERSION}")
    try:
        header, rows = _read_csv(csv_path)
        return _rebuild(meta, header, rows, csv_path)
    except InputError as exc:
        raise InputError(f"{directory}: {exc}") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise InputError(f"{directory}: garbled results ({type(exc).__name__}: {exc})") from None


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        with path.open(newline="") as fh:
            table = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path.name} cannot be read: {exc}") from None
    if not table:
        raise InputError(f"{path.name} is empty (no header)")
    header, rows = table[0], table[1:]
    missing = [c for c in BASE_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path.name} lacks the column(s) {', '.join(missing)}")
    for k, row in enumerate(rows):
        if len(row) != len(header):
            raise InputError(f"{path.name} row {k + 2} has {len(row)} cells, the header "
                             f"{len(header)}")
    return header, rows


def _settings(d: dict[str, Any]) -> HBSettings:
    return HBSettings(int(d["harmonics"]), int(d["samples"]), int(d["subharmonic"]),
                      bool(d.get("kink_correction", True)))


def _float(text: str, what: str) -> float:
    """A finite number of sane size; the row and column named otherwise."""
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value) or abs(value) > 1e12:
        raise InputError(f"{what}: {text!r} is not a finite number of magnitude <= 1e12")
    return value


def _stable(text: str, what: str) -> bool | None:
    flags = {"true": True, "false": False, "": None}
    if text not in flags:
        raise InputError(f"{what}: stable must be true, false or empty (got {text!r})")
    return flags[text]


def _multipliers(pairs: Any) -> np.ndarray | None:
    if pairs is None:
        return None
    return np.array([complex(float(re), float(im)) for re, im in pairs], dtype=complex)


def _rebuild(meta: dict[str, Any], header: list[str], rows: list[list[str]],
             csv_path: Path) -> FrequencyResponse:
    model = model_from_dict(meta["model"])
    vary = str(meta.get("vary", "omega"))
    w_r = meta.get("reference_frequency")
    if not isinstance(w_r, (int, float)) or isinstance(w_r, bool) or not math.isfinite(w_r) \
            or w_r <= 0:
        raise InputError(f"response.json: reference_frequency must be a finite number > 0 "
                         f"(got {w_r!r})")
    tol = meta.get("options", {}).get("tol", 1e-10)
    if not isinstance(tol, (int, float)) or not math.isfinite(tol) or tol <= 0:
        raise InputError(f"response.json: options.tol must be a finite number > 0 (got {tol!r})")
    col = {name: k for k, name in enumerate(header)}
    if vary != "omega" and vary not in col:
        raise InputError(f"{csv_path.name} lacks the column {vary!r} of its parameter curve")
    mu_count = sum(1 for name in header if name.startswith("mu") and name.endswith("_re"))
    specials = [_special(d) for d in meta["special_points"]]
    branches: list[Branch] = []
    r = s = 0  # next CSV row and next special point
    for bm in meta["branches"]:
        b_model = model_from_dict(bm["model"]) if "model" in bm else model
        settings = _settings(bm["settings"])
        if settings.subharmonic != int(bm["q"]):
            raise InputError(f"branch {bm['index']}: q {bm['q']} but settings say "
                             f"{settings.subharmonic}")
        coef_cols = coefficient_columns(b_model.ndof, settings.harmonics)
        missing = [c for c in coef_cols if c not in col]
        if missing:
            raise InputError(f"{csv_path.name} lacks the coefficient column(s) "
                             f"{', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
        n_points = int(bm["points"])
        if r + n_points > len(rows):
            raise InputError(f"{csv_path.name} has {len(rows)} rows; response.json expects more")
        points = []
        for row in rows[r: r + n_points]:
            where = f"{csv_path.name} row {r + 2}"
            if row[col["branch"]] != str(bm["index"]):
                raise InputError(f"{where} belongs to branch {row[col['branch']]!r}, expected "
                                 f"{bm['index']}")
            points.append(_point(row, col, mu_count, coef_cols, b_model.ndof, where, vary, tol))
            r += 1
        n_special = int(bm["special_points"])
        branches.append(Branch(
            index=int(bm["index"]), model=b_model, settings=settings, points=points,
            special=specials[s: s + n_special], parent=bm["parent"], origin=bm["origin"],
            message=str(bm["message"]), evaluations=int(bm["evaluations"]),
            rejoin=None if bm.get("rejoin") is None else (float(bm["rejoin"][0]),
                                                           float(bm["rejoin"][1])), vary=vary,
            status=str(bm.get("status", ""))))
        s += n_special
    if r != len(rows):
        raise InputError(f"{csv_path.name} has {len(rows)} rows, response.json accounts for {r}")
    if s != len(specials):
        raise InputError(f"response.json lists {len(specials)} special points, its branches {s}")
    return FrequencyResponse(model=model, settings=_settings(meta["settings"]), branches=branches,
                             options=meta["options"], message=str(meta["message"]), vary=vary,
                             status=str(meta.get("status", "complete")),
                             status_reason=str(meta.get("status_reason", "")))


def _point(row: list[str], col: dict[str, int], mu_count: int, coef_cols: list[str],
           ndof: int, where: str, vary: str = "omega", tol: float = 1e-10) -> BranchPoint:
    mu = []
    for k in range(1, mu_count + 1):
        re, im = row[col[f"mu{k}_re"]], row[col[f"mu{k}_im"]]
        if re == "" and im == "":
            break
        mu.append(complex(_float(re, where), _float(im, where)))
    coef = np.array([_float(row[col[c]], f"{where}, column {c}")
                     for c in coef_cols]).reshape(ndof, -1)
    omega = _float(row[col["omega"]], f"{where}, column omega")
    if omega <= 0:
        raise InputError(f"{where}, column omega: {omega!r} must be > 0")
    residual = _float(row[col["residual"]], f"{where}, column residual")
    if not 0 <= residual <= tol:
        raise InputError(f"{where}, column residual: {residual:g} is above the tolerance "
                         f"{tol:g} the result was computed to (not a solution)")
    try:
        iterations = int(row[col["iterations"]])
    except ValueError:
        raise InputError(f"{where}, column iterations: {row[col['iterations']]!r} is not an "
                         "integer") from None
    return BranchPoint(
        omega=omega, coefficients=coef,
        multipliers=np.array(mu, dtype=complex) if mu else None,
        stable=_stable(row[col["stable"]], where),
        iterations=iterations, residual=residual,
        parameter=None if vary == "omega" else _float(row[col[vary]], f"{where}, column {vary}"))


def _special(d: dict[str, Any]) -> SpecialPoint:
    return SpecialPoint(
        kind=str(d["kind"]), omega=float(d["omega"]), branch=int(d["branch"]),
        index=int(d["index"]), coefficients=np.array(d["coefficients"], dtype=float),
        multipliers=_multipliers(d.get("multipliers")), detail=str(d.get("detail", "")),
        parameter=None if d.get("parameter") is None else float(d["parameter"]))

