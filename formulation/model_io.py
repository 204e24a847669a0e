"""Models from TOML files.

Three kinds, chosen by ``model``:

    model = "sdof"          # Eq. (6)
    I = 1.0                 # default 1
    K = 1.0                 # default 1
    C = 0.05                # or zeta = 0.025
    alpha = 0.25
    b = 0.1745              # or b_plus and b_minus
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

Unknown keys are errors, never silently ignored.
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


def load_model(path: str | Path):
    """Read a model from a TOML file (see the module docstring for the format)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"model file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"model file {path} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"model file {path} is not valid TOML: {exc}") from None
    try:
        return model_from_dict(data)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def model_from_dict(data: dict[str, Any]):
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


def _clearance(table: dict, where: str) -> Clearance:
    sharp = table.get("sharpness")
    sharp = None if sharp is None else _number(table, "sharpness", where)
    alpha = _number(table, "alpha", where)
    if "b" in table:
        if "b_plus" in table or "b_minus" in table:
            raise InputError(f"{where}: give 'b' or 'b_plus'/'b_minus', not both")
        return Clearance.symmetric(alpha, _number(table, "b", where), sharp)
    return Clearance(alpha, _number(table, "b_plus", where), _number(table, "b_minus", where),
                     sharp)


def _harmonics(table: dict, where: str, amp_key: str = "Tp", phase_key: str = "phi",
               scale: float = 1.0) -> tuple[Harmonic, ...]:
    out = []
    if amp_key in table:
        out.append(Harmonic(scale * _number(table, amp_key, where), 1,
                            _number(table, phase_key, where, 0.0)))
    for k, h in enumerate(table.get("harmonic", [])):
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
                    "torque"}, where)
    inertias = d.get("inertias")
    if not isinstance(inertias, list) or not inertias:
        raise InputError(f"{where} needs 'inertias', a list of positive numbers")
    inertias = tuple(_number({"inertia": v}, "inertia", where) for v in inertias)
    names = tuple(str(n) for n in d.get("inertia_names", ()))
    conns: list = []
    for k, t in enumerate(d.get("spring", [])):
        w = f"spring {k + 1}"
        _check_keys(t, {"name", "between", "k"}, w)
        conns.append(Spring(*_between(t, w), _number(t, "k", w), name=t.get("name", "")))
    for k, t in enumerate(d.get("damper", [])):
        w = f"damper {k + 1}"
        _check_keys(t, {"name", "between", "c"}, w)
        conns.append(Damper(*_between(t, w), _number(t, "c", w), name=t.get("name", "")))
    for k, t in enumerate(d.get("clearance", [])):
        w = f"clearance {k + 1}"
        _check_keys(t, {"name", "between", "K"} | _CLEARANCE_KEYS, w)
        conns.append(ClearanceSpring(*_between(t, w), _number(t, "K", w), _clearance(t, w),
                                     name=t.get("name", "")))
    torques = []
    for k, t in enumerate(d.get("torque", [])):
        w = f"torque {k + 1}"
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
    return TorsionalChain(inertias, tuple(conns), tuple(torques), names)
