"""The design problem: decision variables with bounds, load cases, the objective measure over a
band, and the constraints, validated once at the door.

    minimise over mu in [lower, upper]:  max over load cases c, over every periodic solution
        in the band, of J(a, w; p_c(mu))                      (the highest peak, or band edge)
    subject to  g_j(mu) <= limit_j  (or >=)                     (measure constraints, statics)

Each decision variable is a model scalar (``b``, ``alpha``, ``zeta``, a chain's ``clutch.K``,
any name of :class:`clearance_hbm.problem.ParameterLens`), which moves the residual's parameter
vector along a straight line, so p_c(mu) = p_c + P (mu - mu_c) with a constant matrix P: the
derivative of anything in p is that in mu through P, exactly.

A load case is the base model with some parameter values replaced (``Tm`` of idle, ``Fp`` of
full load); the design variables then act on every load case alike.

Constraints (:func:`parse_constraint`):

    MEASURE@OMEGA<=LIMIT         the measure at one frequency, for every periodic solution
                                 there (each branch that crosses it, stable or not)
    MEASURE@LO:HI<=LIMIT         the same over a band (the highest peak or band edge; <= only)
    mean_in_first_stage          the static mean point of the first clearance inside its
    mean_in_stage:STAGE[@NAME]   first stage (or STAGE = second_positive, second_negative)
    [CASE] ...                   only for the named load case (default: every load case)

``>=`` may replace ``<=`` at a frequency. Frequencies are in rad/s here; the command line
converts from Omega.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from clearance_hbm.frf import FRFOptions
from clearance_hbm.problem import ParameterLens
from formulation.equations import Model, numeric_equations
from formulation.errors import InputError
from formulation.measures import parse_measure
from formulation.residual import HBSettings, build_residual

#: the stages a mean point may be required to sit in (formulation.summary.STAGES)
STAGES = ("first", "second_positive", "second_negative")
MEASURE, STATIC = "measure", "mean_in_stage"


@dataclass(frozen=True)
class Variable:
    """One decision variable: a model scalar and its bounds."""

    name: str
    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"a design variable needs a name (got {self.name!r})")
        for end in ("lower", "upper"):
            v = getattr(self, end)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or \
                    not math.isfinite(v):
                raise InputError(f"{self.name}: the {end} bound must be a finite number "
                                 f"(got {v!r})")
            object.__setattr__(self, end, float(v))
        if not self.lower < self.upper:
            what = "empty" if self.lower == self.upper else "inverted"
            raise InputError(f"{self.name}: the bounds {self.lower:g}:{self.upper:g} are {what}"
                             " (need lower < upper)")

    @property
    def width(self) -> float:
        return self.upper - self.lower


def parse_variable(text: str) -> Variable:
    """``NAME=LO:HI`` (the command line's ``--vary``)."""
    name, sep, rest = str(text).partition("=")
    lo, colon, hi = rest.partition(":")
    if not sep or not colon or not name.strip():
        raise InputError(f"--vary must be NAME=LO:HI (got {text!r})")
    try:
        lower, upper = float(lo), float(hi)
    except ValueError:
        raise InputError(f"--vary {text!r}: the bounds must be numbers") from None
    return Variable(name.strip(), lower, upper)


@dataclass(frozen=True)
class LoadCase:
    """The base model with ``parameters`` replaced (names of ``model.parameters()`` or the
    lens names ``zeta``, ``Fm``, ``Fp``). ``dynamic`` False: a load case for static
    constraints only (the idle mean torque of a mean-point requirement), without responses
    and not part of the objective."""

    name: str
    parameters: Mapping[str, float] = field(default_factory=dict)
    dynamic: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", self.name):
            raise InputError(f"a load case needs a name of letters, digits, _ . - "
                             f"(got {self.name!r})")
        if not isinstance(self.dynamic, bool):
            raise InputError(f"load case {self.name}: dynamic must be true or false")
        object.__setattr__(self, "parameters", dict(self.parameters))

    def apply(self, model: Model) -> Model:
        out = model
        for name, value in self.parameters.items():
            lens = ParameterLens.of(out, name)
            try:
                out = lens.model_at(out, value)
            except InputError as exc:
                raise InputError(f"load case {self.name}: {exc}") from None
        return out


def parse_load_case(text: str) -> LoadCase:
    """``NAME:PARAM=VALUE,PARAM=VALUE[,static]`` (the command line's inline ``--load-case``;
    ``static``: for static constraints only)."""
    name, colon, rest = str(text).partition(":")
    values: dict[str, float] = {}
    parts = [s.strip() for s in rest.split(",") if s.strip()]
    dynamic = "static" not in parts
    for item in (s for s in parts if s != "static"):
        key, eq, value = item.partition("=")
        try:
            values[key.strip()] = float(value)
        except ValueError:
            raise InputError(f"load case {text!r}: {item!r} is not PARAM=NUMBER") from None
        if not eq or not key.strip():
            raise InputError(f"load case {text!r}: {item!r} is not PARAM=NUMBER")
    if not colon or not (values or not dynamic):
        raise InputError(f"a load case is NAME:PARAM=VALUE[,PARAM=VALUE...][,static] or a "
                         f"TOML file (got {text!r})")
    return LoadCase(name.strip(), values, dynamic)


@dataclass(frozen=True)
class Constraint:
    """One requirement (see the module docstring). ``omega`` (at one frequency) or ``band``
    (over a band), rad/s, for measures; ``stage`` and ``clearance`` for the statics, whose
    value is the torque margin of the clearance's mean torque to the stage's boundary (N m in
    the model's units, >= 0 when the mean point is inside): limit 0, sense >=."""

    kind: str
    text: str
    sense: str = "<="
    limit: float = 0.0
    measure: str | None = None
    omega: float | None = None
    band: tuple[float, float] | None = None
    stage: str = "first"
    clearance: str | None = None
    load_case: str | None = None

    @property
    def sign(self) -> float:
        """+1 for <=, -1 for >=: sign (value - limit) <= 0 is feasible."""
        return 1.0 if self.sense == "<=" else -1.0

    def violation(self, value: float) -> float:
        return max(0.0, self.sign * (value - self.limit))


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_constraint(text: str, frequency_scale: float = 1.0) -> Constraint:
    """A :class:`Constraint` from its text; frequencies are multiplied by
    ``frequency_scale`` (w_r to turn Omega into rad/s)."""
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"a constraint must be a non-empty string (got {text!r})")
    original = text.strip()
    body, case = original, None
    m = re.fullmatch(r"\[\s*([^\]]+?)\s*\]\s*(.+)", body)
    if m:
        case, body = m.group(1), m.group(2).strip()
    static = re.fullmatch(r"mean_in_(first)_stage(?:@(\S+))?|mean_in_stage:(\w+)(?:@(\S+))?",
                          body)
    if static:
        stage = static.group(1) or static.group(3)
        if stage not in STAGES:
            raise InputError(f"constraint {original!r}: the stage must be one of "
                             f"{', '.join(STAGES)} (got {stage!r})")
        return Constraint(STATIC, original, ">=", 0.0, stage=stage,
                          clearance=static.group(2) or static.group(4), load_case=case)
    m = re.fullmatch(r"(.+?)\s*(<=|>=)\s*(" + _NUMBER + r")", body)
    if not m:
        raise InputError(f"constraint {original!r}: expected MEASURE@OMEGA<=LIMIT, "
                         "MEASURE@LO:HI<=LIMIT (or >=), mean_in_first_stage or "
                         "mean_in_stage:STAGE, optionally after [LOAD_CASE]")
    left, sense, limit = m.group(1), m.group(2), float(m.group(3))
    measure, at, where = left.rpartition("@")
    band = re.fullmatch(rf"\s*({_NUMBER})\s*:\s*({_NUMBER})\s*", where)
    point = re.fullmatch(rf"\s*({_NUMBER})\s*", where)
    if not at or not measure.strip() or not (band or point):
        raise InputError(f"constraint {original!r}: a measure constraint needs @OMEGA or "
                         "@LO:HI after the measure (e.g. torque_p2p@1.4<=0.5)")
    if not math.isfinite(limit):
        raise InputError(f"constraint {original!r}: the limit must be finite")
    if point:
        omega = float(point.group(1)) * frequency_scale
        if not (math.isfinite(omega) and omega > 0):
            raise InputError(f"constraint {original!r}: the frequency must be > 0")
        return Constraint(MEASURE, original, sense, limit, measure.strip(), omega=omega,
                          load_case=case)
    lo, hi = (float(band.group(i)) * frequency_scale for i in (1, 2))
    if sense == ">=":
        raise InputError(f"constraint {original!r}: over a band only <= is available (the "
                         "highest value of every periodic solution there); give a lower limit "
                         "at a frequency instead (MEASURE@OMEGA>=LIMIT)")
    if not (0 < lo < hi and math.isfinite(hi)):
        raise InputError(f"constraint {original!r}: the band must be 0 < LO < HI "
                         f"(got {band.group(1)}:{band.group(2)})")
    return Constraint(MEASURE, original, sense, limit, measure.strip(), band=(lo, hi),
                      load_case=case)


@dataclass
class DesignProblem:
    """Everything :func:`optimisation.optimise` needs. ``band`` in rad/s; ``load_cases``
    empty: one case, the model itself (named ``base``)."""

    model: Model
    variables: Sequence[Variable]
    objective: str = "p2p"
    band: tuple[float, float] = (0.2, 1.6)
    constraints: Sequence[Constraint] = ()
    load_cases: Sequence[LoadCase] = ()
    settings: HBSettings = HBSettings(8, 170)
    frf: FRFOptions = FRFOptions()

    def __post_init__(self) -> None:
        self.variables = tuple(self.variables)
        self.constraints = tuple(self.constraints)
        self.load_cases = tuple(self.load_cases) or (LoadCase("base"),)
        self.validate()

    # -- validation at the door ----------------------------------------------------------------
    def validate(self) -> None:
        if not isinstance(self.model, Model):
            raise InputError(f"model must be a model object (got {type(self.model).__name__})")
        if not isinstance(self.settings, HBSettings):
            raise InputError("settings must be an HBSettings")
        if not isinstance(self.frf, FRFOptions):
            raise InputError("frf must be an FRFOptions")
        if not self.variables:
            raise InputError("give at least one design variable (--vary NAME=LO:HI)")
        if any(not isinstance(v, Variable) for v in self.variables):
            raise InputError("variables must be Variable objects")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise InputError(f"a design variable is given twice ({', '.join(names)})")
        cases = [c.name for c in self.load_cases]
        if len(set(cases)) != len(cases):
            raise InputError(f"a load case name is given twice ({', '.join(cases)})")
        if not any(c.dynamic for c in self.load_cases):
            raise InputError("every load case is static: the objective needs one with a "
                             "response")
        lo, hi = self.band
        for v in (lo, hi):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or \
                    not math.isfinite(v) or v <= 0:
                raise InputError(f"the band must be two finite frequencies > 0 (got {lo!r}, "
                                 f"{hi!r})")
        if not lo < hi:
            what = "empty" if lo == hi else "inverted"
            raise InputError(f"the band {lo:g} .. {hi:g} rad/s is {what} (need low < high)")
        self.band = (float(lo), float(hi))
        self._models = [c.apply(self.model) for c in self.load_cases]
        self._lenses = []
        for case, model in zip(self.load_cases, self._models):
            lenses = [ParameterLens.of(model, n) for n in names]
            targets = [lens.target for lens in lenses]
            if len(set(targets)) != len(targets):
                raise InputError(f"design variables {', '.join(names)} move the same model "
                                 "parameter twice")
            fixed = set(case.parameters) & set(names)
            if fixed:
                raise InputError(f"load case {case.name} fixes the design variable(s) "
                                 f"{', '.join(sorted(fixed))}")
            self._lenses.append(lenses)
        for corner in self._corners():
            for i in range(len(self.load_cases)):
                self.model_at(i, corner)  # every corner of the box is a valid model
        for case, model in zip(self.load_cases, self._models):
            if case.dynamic:
                build_residual(model, self.settings)  # harmonics hold the excitation orders
                parse_measure(self.objective, model, self.settings)
        for c in self.constraints:
            self._check_constraint(c, cases)

    def _check_constraint(self, c: Constraint, cases: list[str]) -> None:
        if not isinstance(c, Constraint):
            raise InputError("constraints must be Constraint objects (parse_constraint)")
        if c.load_case is not None and c.load_case not in cases:
            raise InputError(f"constraint {c.text!r}: unknown load case {c.load_case!r}; the "
                             f"load cases are {', '.join(cases)}")
        for i in self.cases_of(c):
            model = self._models[i]
            if c.kind == MEASURE and not self.load_cases[i].dynamic:
                raise InputError(f"constraint {c.text!r}: load case {self.load_cases[i].name} "
                                 "is static (no response); a measure needs a dynamic one")
            if c.kind == MEASURE:
                try:
                    parse_measure(c.measure, model, self.settings)
                except InputError as exc:
                    raise InputError(f"constraint {c.text!r}: {exc}") from None
            else:
                self.clearance_index(c, model)

    def clearance_index(self, c: Constraint, model: Model) -> int:
        couplings = numeric_equations(model).couplings
        if not couplings:
            raise InputError(f"constraint {c.text!r}: the model has no clearance")
        names = [k.name for k in couplings]
        if c.clearance is None:
            index = 0
        elif c.clearance in names:
            index = names.index(c.clearance)
        else:
            raise InputError(f"constraint {c.text!r}: unknown clearance {c.clearance!r}; "
                             f"choose one of {', '.join(names)}")
        law = couplings[index].clearance
        if (c.stage, law.one_sided) in (("second_negative", "plus"),
                                        ("second_positive", "minus")):
            raise InputError(f"constraint {c.text!r}: clearance {names[index]} is one-sided "
                             f"({law.one_sided}); it has no stage {c.stage}")
        return index

    def _corners(self) -> list[np.ndarray]:
        n = len(self.variables)
        out = []
        for k in range(2 ** n):
            out.append(np.array([v.upper if (k >> i) & 1 else v.lower
                                 for i, v in enumerate(self.variables)]))
        return out

    # -- the design map ------------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    @property
    def lower(self) -> np.ndarray:
        return np.array([v.lower for v in self.variables])

    @property
    def upper(self) -> np.ndarray:
        return np.array([v.upper for v in self.variables])

    def mu(self, z: np.ndarray) -> np.ndarray:
        """Design values from the scaled vector z in [0, 1]^n."""
        return self.lower + np.asarray(z, float) * (self.upper - self.lower)

    def z(self, mu: np.ndarray) -> np.ndarray:
        return (np.asarray(mu, float) - self.lower) / (self.upper - self.lower)

    def parameters(self, mu: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, mu)}

    def cases_of(self, c: Constraint) -> list[int]:
        """The load cases a constraint applies to (without a [CASE]: every dynamic one for a
        measure, every one for the statics)."""
        if c.load_case is None:
            return [i for i, lc in enumerate(self.load_cases)
                    if lc.dynamic or c.kind != MEASURE]
        return [[lc.name for lc in self.load_cases].index(c.load_case)]

    def case_model(self, case: int) -> Model:
        """The load case's model at the base design (the model's own values)."""
        return self._models[case]

    def model_at(self, case: int, mu: np.ndarray) -> Model:
        """The validated model of load case ``case`` at design ``mu``."""
        model = self._models[case]
        for lens, value in zip(self._lenses[case], mu):
            model = lens.model_at(model, float(value))
        return model

    def p_base(self, case: int) -> np.ndarray:
        model = self._models[case]
        return build_residual(model, self.settings).parameter_vector(model)

    def directions(self, case: int) -> np.ndarray:
        """P = dp/dmu of load case ``case`` (parameters x variables), constant."""
        size = self.p_base(case).size
        return np.column_stack([lens.direction(size) for lens in self._lenses[case]])

    def p_at(self, case: int, mu: np.ndarray) -> np.ndarray:
        base = np.array([lens.value for lens in self._lenses[case]])
        return self.p_base(case) + self.directions(case) @ (np.asarray(mu, float) - base)

    def response_range(self, case: int) -> tuple[float, float]:
        """The frequencies a full response of load case ``case`` must cover: the band and
        every frequency or band of its measure constraints."""
        lo, hi = self.band
        for c in self.constraints:
            if c.kind == MEASURE and case in self.cases_of(c):
                a, b = c.band if c.band is not None else (c.omega, c.omega)
                lo, hi = min(lo, a), max(hi, b)
        return lo, hi
