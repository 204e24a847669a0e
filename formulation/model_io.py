"""Models from TOML files.

Three kinds, chosen by ``model``:

    model = "sdof"          # Eq. (6)
    I = 1.0                 # default 1
    K = 1.0                 # default 1
    C = 0.05                # or zeta = 0.025
    alpha = 0.25
    b = 0.1745              # or b_plus and b_minus; one of them inf for a one-sided contact
    sharpness = 200.0       # optional: regularised sign instead of the exact law
    Tm = 0.05               # or Fm = T_m/I
    Tp = 0.01               # or Fp = T_p/I; phase phi (default 0)
    [[harmonic]]            # further excitation harmonics T sin(order w t + phase)
    order = 2
    amplitude = 0.002
    phase = 0.0

    model = "two_dof"       # Eq. (4): I1, I2, C, K, alpha, b..., Tm, Tp, phi, drag, [[harmonic]]

    model = "chain"
    inertias = [3.43e-3, 1.37e-4, 2.0e-3]
    inertia_names = ["I1", "I2", "I3"]            # optional
    [[clearance]]  name = "clutch"  between = [0, 1]  K = 1500  alpha = 0.167  b = 0.013
    [[spring]]     between = [1, 2]  k = 19600
    [[damper]]     between = [0, "ground"]  c = 0.1
    [[torque]]     at = 0  mean = 0.2  amplitude = 1.1  (order, phase; or [[torque.harmonic]])
    connection_order = ["clutch", "clutch_damping", "spline"]   # optional, see below

A one-sided contact (a stop) has no transition on one side: its gap there is TOML's own
infinity, written bare (``inf``, not the string ``"inf"``), and the other gap is >= 0 (0: a stop
touching at rest; a preload is a mean torque pressing into it). NLvib's unilateral spring
k_c max(q - 1, 0) from inertia 0 to the ground::

    [[clearance]]  between = [0, "ground"]  K = 100.0  alpha = 0.0  b_plus = 1.0  b_minus = inf

Its parameters are K, alpha and the finite gap only (``clearance0.b_plus``); see
``clearance_hbm/examples/nlvib_ex03.toml``.

The connections are built springs first, then dampers, then clearances, unless
``connection_order`` (every connection's name once) gives their order in the model; that order
is what :func:`model_to_dict` writes for a chain built otherwise, so that a saved model reloads
equal (same structure key, same parameter vector order).

Unknown keys are errors, never silently ignored. :func:`model_to_dict` is the inverse of
:func:`model_from_dict`: it writes every value as given (C rather than zeta, T rather than F),
so a round trip through JSON (which writes floats by repr) is exact.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from .clearance import Clearance
from .errors import InputError, check_finite, check_nonnegative, check_positive
from .excitation import Excitation, Harmonic
from .models import SdofModel, TwoDofModel


def read_toml(path: str | Path, what: str = "model file") -> dict:
    """A TOML file as a dict; a missing, unreadable or invalid file is one InputError naming
    ``what`` it is and the path."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what} {path} is not valid TOML: {exc}") from None


def load_model(path: str | Path):
    """Read a model from a TOML file (see the module docstring for the format)."""
    path = Path(path)
    data = read_toml(path)
    try:
        return model_from_dict(data)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def _label(table: dict, kind: str, k: int) -> str:
    """How messages name an element: its name, or the default its parameters get (``spring0``,
    ``clearance1``: 0-based, as formulation.chain names them)."""
    name = table.get("name")
    return f"{kind} {name}" if isinstance(name, str) and name else f"{kind}{k}"


def _tables(d: dict, key: str, where: str) -> list[dict]:
    """An array of tables ([[key]] in TOML), checked: not a number, not a list of numbers."""
    value = d.get(key, [])
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise InputError(f"{where}: '{key}' must be an array of tables ([[{key}]] sections, "
                         f"got {value!r})")
    return value


def model_from_dict(data: dict[str, Any]):
    if not isinstance(data, dict):
        raise InputError(f"a model description must be a table (a dict; got {data!r})")
    kind = data.get("model")
    builders = {"sdof": _sdof, "two_dof": _two_dof, "chain": _chain}
    if kind not in builders:
        raise InputError(f"'model' must be one of {', '.join(builders)} (got {kind!r})")
    return builders[kind](data)


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)} in {where}; allowed: "
                         f"{', '.join(sorted(allowed))}")


def _number(table: dict, key: str, where: str, default: float | None = None) -> float:
    if key not in table:
        if default is None:
            raise InputError(f"{where} needs '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: '{key}' must be a number (got {value!r})")
    return check_finite(key, value)


def _either(table: dict, a: str, b: str, where: str) -> str:
    if a in table and b in table:
        raise InputError(f"{where}: give '{a}' or '{b}', not both")
    return a if a in table else b


def _gap(table: dict, key: str, where: str) -> float:
    """A gap: a number, or TOML's bare inf for a side without a transition."""
    if key not in table:
        raise InputError(f"{where} needs '{key}' (inf for a one-sided contact without a "
                         "transition on that side)")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: '{key}' must be a number, or inf without quotes for a "
                         f"one-sided contact (got {value!r})")
    value = float(value)
    if math.isnan(value) or value == -math.inf:
        raise InputError(f"{where}: '{key}' must be a number >= 0 or inf (got {value})")
    return value


def _clearance(table: dict, where: str) -> Clearance:
    sharp = table.get("sharpness")
    sharp = None if sharp is None else _number(table, "sharpness", where)
    alpha = _number(table, "alpha", where)
    if "b" in table:
        if "b_plus" in table or "b_minus" in table:
            raise InputError(f"{where}: give 'b' or 'b_plus'/'b_minus', not both")
        if table["b"] == math.inf:
            raise InputError(f"{where}: 'b' = inf leaves no contact on either side; a one-sided "
                             "contact is b_plus = GAP, b_minus = inf (or the other way round)")
        return Clearance.symmetric(alpha, _number(table, "b", where), sharp)
    try:
        return Clearance(alpha, _gap(table, "b_plus", where), _gap(table, "b_minus", where),
                         sharp)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _harmonics(table: dict, where: str, amp_key: str = "Tp", phase_key: str = "phi",
               scale: float = 1.0) -> tuple[Harmonic, ...]:
    out = []
    if amp_key in table:
        out.append(Harmonic(scale * _number(table, amp_key, where), 1,
                            _number(table, phase_key, where, 0.0)))
    for k, h in enumerate(_tables(table, "harmonic", where)):
        w = f"{where} harmonic {k + 1}"
        if not isinstance(h, dict):
            raise InputError(f"{w} must be a table")
        _check_keys(h, {"order", "amplitude", "phase"}, w)
        order = h.get("order", 1)
        if isinstance(order, bool) or not isinstance(order, int):
            raise InputError(f"{w}: 'order' must be an integer >= 1 (got {order!r})")
        out.append(Harmonic(_number(h, "amplitude", w), order, _number(h, "phase", w, 0.0)))
    return tuple(out)


_CLEARANCE_KEYS = {"alpha", "b", "b_plus", "b_minus", "sharpness"}


def _sdof(d: dict) -> SdofModel:
    where = "sdof model"
    _check_keys(d, {"model", "I", "K", "C", "zeta", "Tm", "Fm", "Tp", "Fp", "phi", "harmonic"}
                | _CLEARANCE_KEYS, where)
    I = check_positive("I", _number(d, "I", where, 1.0))
    K = check_positive("K", _number(d, "K", where, 1.0))
    if _either(d, "C", "zeta", where) == "zeta":
        C = 2.0 * check_nonnegative("zeta", _number(d, "zeta", where, 0.0)) * math.sqrt(K * I)
    else:
        C = _number(d, "C", where, 0.0)
    mean = I * _number(d, "Fm", where, 0.0) if _either(d, "Tm", "Fm", where) == "Fm" \
        else _number(d, "Tm", where, 0.0)
    amp_key = _either(d, "Tp", "Fp", where)
    harmonics = _harmonics(d, where, amp_key, scale=I if amp_key == "Fp" else 1.0)
    return SdofModel(I, C, K, _clearance(d, where), Excitation(mean, harmonics))


def _two_dof(d: dict) -> TwoDofModel:
    where = "two_dof model"
    _check_keys(d, {"model", "I1", "I2", "K", "C", "Tm", "Tp", "phi", "drag", "harmonic"}
                | _CLEARANCE_KEYS, where)
    drag = d.get("drag")
    return TwoDofModel(
        _number(d, "I1", where), _number(d, "I2", where), _number(d, "C", where, 0.0),
        _number(d, "K", where, 1.0), _clearance(d, where),
        Excitation(_number(d, "Tm", where, 0.0), _harmonics(d, where)),
        None if drag is None else _number(d, "drag", where))


def _end(value: Any, where: str) -> int | None:
    if value == "ground":
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"{where}: 'between' entries must be inertia indices or \"ground\" "
                         f"(got {value!r})")
    return value


def _between(t: dict, where: str) -> tuple[int, int | None]:
    pair = t.get("between")
    if not (isinstance(pair, list) and len(pair) == 2):
        raise InputError(f"{where}: 'between' must be a pair [i, j] (j may be \"ground\")")
    i = _end(pair[0], where)
    if i is None:
        i, j = _end(pair[1], where), None
        if i is None:
            raise InputError(f"{where}: cannot connect ground to ground")
        return i, j
    return i, _end(pair[1], where)


def _chain(d: dict) -> TorsionalChain:
    where = "chain model"
    _check_keys(d, {"model", "inertias", "inertia_names", "spring", "damper", "clearance",
                    "torque", "connection_order"}, where)
    inertias = d.get("inertias")
    if not isinstance(inertias, list) or not inertias:
        raise InputError(f"{where} needs 'inertias', a list of positive numbers")
    inertias = tuple(_number({"inertia": v}, "inertia", where) for v in inertias)
    names = d.get("inertia_names", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise InputError(f"{where}: 'inertia_names' must be a list of strings (got {names!r})")
    names = tuple(names)
    conns: list = []
    for k, t in enumerate(_tables(d, "spring", where)):
        w = _label(t, "spring", k)
        _check_keys(t, {"name", "between", "k"}, w)
        conns.append(Spring(*_between(t, w), _number(t, "k", w), name=t.get("name", "")))
    for k, t in enumerate(_tables(d, "damper", where)):
        w = _label(t, "damper", k)
        _check_keys(t, {"name", "between", "c"}, w)
        conns.append(Damper(*_between(t, w), _number(t, "c", w), name=t.get("name", "")))
    for k, t in enumerate(_tables(d, "clearance", where)):
        w = _label(t, "clearance", k)
        _check_keys(t, {"name", "between", "K"} | _CLEARANCE_KEYS, w)
        conns.append(ClearanceSpring(*_between(t, w), _number(t, "K", w), _clearance(t, w),
                                     name=t.get("name", "")))
    torques = []
    for k, t in enumerate(_tables(d, "torque", where)):
        w = _label(t, "torque", k)
        _check_keys(t, {"name", "at", "mean", "amplitude", "phase", "order", "harmonic"}, w)
        at = t.get("at")
        if isinstance(at, bool) or not isinstance(at, int):
            raise InputError(f"{w}: 'at' must be an inertia index (got {at!r})")
        harmonics = list(_harmonics(t, w, amp_key="__none__"))
        if "amplitude" in t:
            order = t.get("order", 1)
            if isinstance(order, bool) or not isinstance(order, int):
                raise InputError(f"{w}: 'order' must be an integer >= 1 (got {order!r})")
            harmonics.insert(0, Harmonic(_number(t, "amplitude", w), order,
                                         _number(t, "phase", w, 0.0)))
        torques.append(Torque(at, Excitation(_number(t, "mean", w, 0.0), tuple(harmonics)),
                              name=t.get("name", "")))
    if "connection_order" in d:
        conns = _reorder(conns, d["connection_order"], where)
    return TorsionalChain(inertias, tuple(conns), tuple(torques), names)


def _reorder(conns: list, order: Any, where: str) -> list:
    """Connections in the order named by ``connection_order`` (all of them named, each once)."""
    by_name = {c.name: c for c in conns}
    if (not isinstance(order, list) or any(not isinstance(n, str) for n in order)
            or "" in by_name or len(by_name) != len(conns)
            or sorted(order) != sorted(by_name)):
        raise InputError(f"{where}: 'connection_order' must list every connection's name once "
                         f"(connections: {', '.join(sorted(by_name))}; got {order!r})")
    return [by_name[n] for n in order]


# -- the inverse: models to TOML-shaped dicts ---------------------------------------------------
def model_to_dict(model: Any) -> dict[str, Any]:
    """The TOML-shaped dict :func:`model_from_dict` reads back to an equal model.

    Used to store the model beside saved results (``response.json``); values are written as
    stored in the model (no zeta/F conversions), so nothing is rounded on the way.
    """
    if isinstance(model, SdofModel):
        out: dict[str, Any] = {"model": "sdof", "I": model.I, "K": model.K, "C": model.C}
        out.update(_clearance_dict(model.clearance))
        out["Tm"] = model.excitation.mean
        out.update(_harmonics_dict(model.excitation.harmonics))
        return out
    if isinstance(model, TwoDofModel):
        out = {"model": "two_dof", "I1": model.I1, "I2": model.I2, "K": model.K, "C": model.C}
        out.update(_clearance_dict(model.clearance))
        out["Tm"] = model.excitation.mean
        out.update(_harmonics_dict(model.excitation.harmonics))
        if model.drag is not None:
            out["drag"] = model.drag
        return out
    if isinstance(model, TorsionalChain):
        return _chain_dict(model)
    raise InputError(f"cannot write a model of type {type(model).__name__}; "
                     "known: SdofModel, TwoDofModel, TorsionalChain")


def _clearance_dict(c: Clearance) -> dict[str, Any]:
    out: dict[str, Any] = {"alpha": c.alpha}
    if c.is_symmetric:
        out["b"] = c.b_plus
    else:
        out["b_plus"], out["b_minus"] = c.b_plus, c.b_minus
    if c.sharpness is not None:
        out["sharpness"] = c.sharpness
    return out


def _harmonic_table(h: Harmonic) -> dict[str, Any]:
    return {"order": h.order, "amplitude": h.amplitude, "phase": h.phase}


def _harmonics_dict(harmonics: tuple[Harmonic, ...]) -> dict[str, Any]:
    """Tp/phi for a leading first-order harmonic (the paper's form), the rest as [[harmonic]];
    the reader puts Tp first, so the order of the harmonics is kept."""
    out: dict[str, Any] = {}
    rest = list(harmonics)
    if rest and rest[0].order == 1:
        out["Tp"], out["phi"] = rest[0].amplitude, rest[0].phase
        rest = rest[1:]
    if rest:
        out["harmonic"] = [_harmonic_table(h) for h in rest]
    return out


def _chain_dict(chain: TorsionalChain) -> dict[str, Any]:
    out: dict[str, Any] = {"model": "chain", "inertias": list(chain.inertias),
                           "inertia_names": list(chain.inertia_names)}
    tables: dict[str, list] = {"spring": [], "damper": [], "clearance": []}
    for e in chain.connections:
        t: dict[str, Any] = {"name": e.name, "between": [e.i, "ground" if e.j is None else e.j]}
        if isinstance(e, Spring):
            t["k"] = e.k
            tables["spring"].append(t)
        elif isinstance(e, Damper):
            t["c"] = e.c
            tables["damper"].append(t)
        else:
            t["K"] = e.K
            t.update(_clearance_dict(e.clearance))
            tables["clearance"].append(t)
    out.update({kind: rows for kind, rows in tables.items() if rows})
    torques = []
    for tq in chain.torques:
        t = {"name": tq.name, "at": tq.at, "mean": tq.excitation.mean}
        harmonics = tq.excitation.harmonics
        if harmonics:
            first = harmonics[0]
            t.update({"amplitude": first.amplitude, "order": first.order, "phase": first.phase})
            if len(harmonics) > 1:
                t["harmonic"] = [_harmonic_table(h) for h in harmonics[1:]]
        torques.append(t)
    if torques:
        out["torque"] = torques
    # the reader's default order is springs, dampers, clearances; say so when the model differs
    default = [t["name"] for kind in ("spring", "damper", "clearance") for t in tables[kind]]
    order = [e.name for e in chain.connections]
    if order != default:
        out["connection_order"] = order
    return out
