"""Floquet multipliers along a branch by a cheap method, with an exact one wherever the cheap
one cannot vouch for the exact one's verdict.

Generic: two monitors of the same periodic solution, each returning an object with
``multipliers`` (and ``max_abs``): ``exact`` (for the harmonic balance, Hill's method, whose
cost grows as the cube of the truncation's size) and ``cheap`` (the frequency response uses
the monodromy of the orbit, 2 ndof x 2 ndof, on many-DOF models, and Hill's exponents followed
from the previous point, :mod:`continuation.hill_tracking`, on one DOF; ``cheap`` may return
None where it cannot stand in, and the exact method then runs). Nothing here knows what they
compute. The stability verdict is max |mu| < 1; the cheap result stands at a point only if it
cannot be on the other side of 1 from the exact one there:

- the exact method has been run on this branch and its last run (a *check*) agreed with the
  cheap one: |max|mu_exact| - max|mu_cheap|| = d <= ``agreement`` (while they disagree, the
  cheap method is tried again only after 1, 2, 4, ... 16 points of the exact method alone);
- the cheap max |mu| is farther from 1 than ``margin`` + 3 d (a difference three times the
  last one measured is still on the same side; the margin keeps the exact method at every
  point next to a stability change, so that the sign changes of the multiplier test functions
  are seen on the exact method's values);
- the cheap max |mu| has not moved more than ``drift`` since the check, and the cheap result's
  ``signature`` (for the orbit monodromy, how many transition crossings the orbit has) is the
  check's: the two methods disagree most where the orbit's contacts appear or vanish (a
  shallow contact of a stiff stop is where the orbit monodromy is off, because the truncated
  series' contact times are), so every such change is checked. Where the checks keep finding
  the cheap result equal to the exact one (d <= ``same``: the tracker follows the exact
  method's own eigenvalues), this drift doubles after each such check up to ``max_drift``,
  and it is ``drift`` again after any other check (Fig. 14's default frequency response at
  H 24: 62 drift checks became 18 and 104 full eigenproblems 64, with the same verdicts and
  special points against the full method at every point on Case 2, Fig. 14 and Fig. 12 at
  H 12 and H 24).

Everywhere else the exact method runs, becomes the new check and its result is the point's,
unless it fails its own consistency check (``reliable``; for Hill's method, Liouville's product
of its multipliers off by more than 1 %: its selection of exponents has gone wrong, which on the
10-inertia chain at H 12 happens at most points, while the orbit monodromy holds Liouville's
product exactly). Such a check says nothing about the agreement: the cheap result stands at
that point, the check's max |mu| and signature are kept (d counted as 0), and the cheap result
stands without checks for the next 2, 4, ... ``max_quiet`` points (doubling while the checks
stay inconsistent), after which the exact method runs where the next check is due.
Where the cheap result is exact itself (``is_exact``: for the orbit monodromy, an orbit without
transition crossings or tangencies, which is the linear system's, where the orbit and its
monodromy are exact and Hill's selection adds nothing), it stands without a check and the next
point where it is not is checked as a first one (on the 10-inertia chain at Omega 0.2 such a
check was the curve's first Hill eigenproblem, and it counted towards Hill's consistent results).
A cheap method may come with its own estimate of the error of its max |mu| (``error``; for the
orbit monodromy, how far the truncation's displacement of the orbit's contact times moves it,
:mod:`formulation.monodromy`). It costs about as much again as the cheap result, so it is asked
for only where the exact method is about to run for a re-check (drift or signature): where e
(the estimate) is within ``agreement`` and the cheap max |mu| is farther from 1 than ``margin``
+ 3 e, the cheap result passes the check itself and stands (counted in :attr:`Screen.vouched`),
and d stays the difference last measured. (A larger e would pass the verdict but store a max
|mu| as far off: on example 03 at H 32 the orbit's 2.41-3.20 over Omega 0.673-0.689 against
shooting's 2.61-3.40, e 0.32-0.38; with e bounded, the exact method runs there, finds them apart
and stands in, as for any check that disagrees. The bound costs clutch_and_gear's default curve
at H 24 304 full eigenproblems against 172, at H 12 145 against 129, the 10-inertia chain at H
24 13 against 12.) The first check of a branch and every point next to 1 still take the exact
method: d is a measured difference between the two methods, and next to a stability change the
sign changes of the test functions are to be seen on the exact method's values (letting
estimates pass checks there too, and decide sign changes where they were small at both ends,
lost both Neimark-Sacker points of NLvib's example 03 at H 21 when the curve ran from 0.8 down
to 0.5 rad/s: the two methods' changes lie apart). Where the estimate is large the exact method
runs as before: on example 03 the orbit monodromy's verdict is wrong at 5 of 37 points that
shooting checked (Omega 0.48-0.52, shallow contacts of the stiff stop), and its estimate there
is 0.29 to 1.4. Hill's full eigenproblems with and without the estimates (measured before e was
bounded by ``agreement``), the same special points and the same verdict at every point where |
|mu| - 1 | > 0.02 (1008 to 1150 counted per curve): the 10-inertia chain at H 24 (Omega 0.2-1.0,
no switching) 36 against 67 (33.5 against 47.3 s, the faster of two runs each),
clutch_and_gear.toml's default curve at H 24 230 against 485 (31.5 against 45.4 s of three) and
at H 12 480 against 631 (11.1 against 11.9 s), the chain's default at H 12 5 against 6.

A test function of the multipliers that changes sign between two points is re-evaluated with
the exact method at both (:meth:`Screen.ends`, which the continuation engine calls there) and
the change is located with the exact method at every trial point, so special points are the
exact method's, located as without the screen. Where the exact method fails its consistency
check at an end, that counts as a failed check (a quiet run starts or doubles) and the cheap
result stands at that end; the trial points then take the cheap result, unless the exact one
held at the first end, where they try the exact method first (:meth:`Screen.ends`). Within a
quiet run, events are decided and located by the cheap result without trying the exact
method.

Where the exact method's results keep failing their consistency check they cannot check the
cheap one: once at least ``retire`` of them have been computed on a branch and more have failed
than held, the exact method is retired there (:attr:`Screen.retired`): the cheap result stands
at every point and decides and locates every event. A branch can start retired: the
frequency response does so for a branch switched from a retired one where the exact method
fails its check at the bifurcation itself (the new branch's first points are the parent's
orbit). On the 10-inertia chain at H 12 this left 10 of Hill's 450 x 450 eigenproblems on the
primary branch, against 34, and none of the 882 x 882 ones on the period-2 branch, against
10 (7 of which had failed the check), with the same special points and verdicts; with the
orbits without contacts left unchecked, 6 (Hill retired after 2 results that held and 3 that
failed, at Omega 0.71012 instead of 0.74552), the same 7 special points within 2.2e-16 and
the same verdict at all 1170 counted points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Hashable

from formulation.errors import InputError, check_int, check_positive

from .problem import ContinuationPoint

Method = Callable[[ContinuationPoint], Any]


@dataclass(frozen=True)
class ScreenOptions:
    """margin : the cheap result stands only if its max |mu| is farther than margin + 3 d from
        1 (d the last check's difference). agreement : a check differing by more turns the
        screen off until a check agrees again. drift : a check once the cheap max |mu| has
        moved this far from the last check's; max_drift : how far that grows (doubling) while
        the checks find the cheap result within ``same`` of the exact one. max_quiet : the
        longest run of points without checks after checks whose exact results fail their
        consistency check (the runs double from 2 up to it). retire : after this many exact
        results on a branch, the exact method is retired there once more of them have failed
        their consistency check than held it.

    The defaults were set on the frequency responses of Case 2, Fig. 14 and Fig. 12 (H 12 and
    24), NLvib's example 03 at H 21 and the 10-inertia chain: with them every verdict where
    the full method's | |mu| - 1 | > 0.02 and every special point was the full method's
    (benchmarks/bench_stability.py, tests/test_stability_screen.py); margin 0.02 and drift 0.05
    gave the same verdicts on the one-DOF cases and 185 full eigenproblems on the chain's
    curve (Omega 0.2-1.0) against 129. On that curve max_quiet 64 took 43 full eigenproblems
    for its checks against 60 with 16 (most of them failing Liouville's check), with the same
    special points and verdicts."""

    margin: float = 0.01
    agreement: float = 0.01
    drift: float = 0.1
    max_drift: float = 0.4
    same: float = 1e-8
    max_quiet: int = 64
    retire: int = 4

    def __post_init__(self) -> None:
        for name in ("margin", "agreement", "drift", "max_drift", "same"):
            check_positive(name, getattr(self, name))
        check_int("max_quiet", self.max_quiet, 1)
        check_int("retire", self.retire, 1)
        if self.max_drift < self.drift:
            raise InputError(f"max_drift must be >= drift (got {self.max_drift:g} < "
                             f"{self.drift:g})")


class Screen:
    """The monitor of one branch: call it at every point; :meth:`exact` where only the exact
    method will do. ``is_exact(data)`` tells an exact result from a cheap one (a cheap result
    can be exact too, where its method is: it then stands as the exact one); ``signature``
    (optional) reads the structure of a cheap result that must not change without a check;
    ``reliable`` is the exact result's consistency check; ``retired``: the exact method is
    not to be tried on this branch (the cheap result everywhere, unless it returns None);
    ``error(cp, cheap)`` (optional) is the cheap result's estimate of the error of its max |mu|
    (module docstring; NaN: none)."""

    def __init__(self, cheap: Method, exact: Method, is_exact: Callable[[Any], bool],
                 options: ScreenOptions = ScreenOptions(),
                 signature: Callable[[Any], Hashable] | None = None,
                 reliable: Callable[[Any], bool] | None = None, retired: bool = False,
                 error: Callable[[ContinuationPoint, Any], float] | None = None) -> None:
        self._cheap, self._exact, self._is_exact = cheap, exact, is_exact
        self._error = error
        self.vouched = 0  # checks that the cheap result's own estimate passed
        self.options = options
        self._signature = signature or (lambda data: None)
        self._reliable = reliable or (lambda data: True)
        self._check: tuple[float, float, Hashable] | None = None  # (cheap max, d, signature)
        self.cheap_count = 0
        self.exact_count = 0
        self.unreliable = 0  # exact results that failed their consistency check
        self.consistent = 0  # exact results that held it
        self.retired = bool(retired)
        self.reasons: dict[str, int] = {}  # why the exact method ran, counted
        self._backoff = 1  # points between tries of the cheap method while they disagree
        self._skip = 0
        self._quiet_backoff = 1  # points without checks after inconsistent exact results
        self._quiet = 0
        self._drift = options.drift  # the drift that calls the next check
        self._trials_exact = False  # see ends

    def _cheap_at(self, cp: ContinuationPoint) -> Any:
        """The cheap method at cp, counted (cheap_count)."""
        self.cheap_count += 1
        return self._cheap(cp)

    def _vouched(self, cp: ContinuationPoint, cheap: Any) -> bool:
        """Does the cheap result's own error estimate e pass a check: is e within
        ``agreement`` (what a measured difference may be for the cheap result to stand) and its
        max |mu| farther from 1 than ``margin`` + 3 e (the rule for the last check's difference
        d)? False without ``error``. Without the first condition, a verdict right by a wide
        margin stood with its max |mu| as far off as e says: NLvib's example 03 at H 32 stored
        the orbit monodromy's 2.41-3.20 over Omega 0.673-0.689 against shooting's (and Hill's)
        2.61-3.40, e 0.32-0.38."""
        if self._error is None:
            return False
        e = float(self._error(cp, cheap))
        if not (e <= self.options.agreement and
                abs(float(cheap.max_abs) - 1.0) > self.options.margin + 3.0 * e):
            return False
        self.vouched += 1
        return True

    def _holds(self, exact: Any) -> bool:
        """Does an exact result hold its consistency check? One that fails starts a quiet run
        twice the last one and may retire the exact method (module docstring)."""
        if self._reliable(exact):
            self.consistent += 1
            return True
        self.unreliable += 1
        self._quiet_backoff = min(2 * self._quiet_backoff, self.options.max_quiet)
        self._quiet = self._quiet_backoff
        if self.unreliable + self.consistent >= self.options.retire and \
                self.unreliable > self.consistent:
            self.retired = True
        return False

    def __call__(self, cp: ContinuationPoint) -> Any:
        self._trials_exact = False  # the last event's trials are over
        if self._skip > 0 and not self.retired:
            # the methods disagreed at the last checks: the exact method alone, the cheap one
            # tried again after 1, 2, 4, ... 16 points (where they disagree along a whole
            # stretch, as on a stiff stop's shallow contacts, the cheap one is mostly spared)
            self._skip -= 1
            self.reasons["disagreement"] = self.reasons.get("disagreement", 0) + 1
            self.exact_count += 1
            exact = self._exact(cp)
            if self._holds(exact):
                return exact
            self._skip = 0
        cheap = self._cheap_at(cp)
        if cheap is not None and self._is_exact(cheap):
            # exact itself (the orbit monodromy of an orbit without contacts): nothing to
            # check; the next point that is not exact is checked as a first one
            self._check = None
            return cheap
        if self.retired and cheap is not None:
            return cheap
        if self._quiet > 0 and cheap is not None:
            # the last check's exact result failed its consistency check: the next checks
            # would most likely too (on the 10-inertia chain 40 of 55 did), so the cheap
            # result stands for 2, 4, ... max_quiet points before the exact method is tried
            # again
            self._quiet -= 1
            return cheap
        if cheap is None:  # the cheap method could not stand in here
            self.reasons["cheap failed"] = self.reasons.get("cheap failed", 0) + 1
            exact = self._exact(cp)
            self.exact_count += 1
            self._check = None if not self._holds(exact) else \
                (float(exact.max_abs), 0.0, None)
            return exact
        top = float(cheap.max_abs)
        sig = self._signature(cheap)
        o = self.options
        if self._check is None:
            why = "first"
        else:
            top0, d, sig0 = self._check
            why = "disagreement" if d > o.agreement else \
                "near 1" if abs(top - 1.0) <= o.margin + 3.0 * d else \
                "drift" if abs(top - top0) > self._drift else \
                "signature" if sig != sig0 else ""
            if not why:
                return cheap
        if why in ("drift", "signature") and self._vouched(cp, cheap):
            # a re-check passed on the cheap result's own estimate; d stays the difference
            # last measured (module docstring: not at a first check, not next to 1)
            self._check = (top, self._check[1], sig)
            self._drift = o.drift
            return cheap
        self.reasons[why] = self.reasons.get(why, 0) + 1
        exact = self._exact(cp)
        self.exact_count += 1
        if not self._holds(exact):
            self._check = (top, 0.0, sig)
            return cheap
        self._quiet_backoff = 1
        d = abs(float(exact.max_abs) - top)
        self._check = (top, d, sig)
        # a check that found the cheap result equal to the exact one (the cheap method follows
        # the exact method's own eigenvalues) spaces the next drift check twice as far
        self._drift = min(2.0 * self._drift, o.max_drift) if d <= o.same else o.drift
        self._backoff = min(2 * self._backoff, 16) if d > o.agreement else 1
        self._skip = self._backoff - 1 if d > o.agreement else 0
        return exact

    def exact(self, cp: ContinuationPoint) -> Any:
        """The result that decides an event at cp: its data if that is exact already; within a
        quiet run, the cheap result (the last exact result failed its consistency check);
        else the exact method's, unless that fails its consistency check too, which starts or
        doubles a quiet run and leaves the event to the cheap result. An exact result that is
        not to be trusted must not overrule one that holds its check: on the 10-inertia chain
        at H 12 Hill's selection, off Liouville's product, hid a period doubling that shooting
        confirms and the orbit monodromy finds. The event's trial points, within the quiet run
        so started, take the cheap result without trying the exact method again."""
        if cp.data is not None and self._is_exact(cp.data):
            return cp.data
        if self._trials_exact:  # a trial point of a change from the exact to the cheap method
            self.exact_count += 1
            exact = self._exact(cp)
            if self._reliable(exact):
                return exact
            return cp.data if cp.data is not None else self._cheap_at(cp)
        quiet = self._quiet > 0 or self.retired
        cheap = cp.data
        if cheap is None and quiet:
            cheap = self._cheap_at(cp)
        if quiet and cheap is not None:
            return cheap
        self.exact_count += 1
        exact = self._exact(cp)
        if self._holds(exact):
            return exact
        if cheap is None and not quiet:  # not tried yet (where it was, it could not stand in)
            cheap = self._cheap_at(cp)
        return exact if cheap is None else cheap

    def ends(self, a: ContinuationPoint, b: ContinuationPoint) -> tuple[Any, Any]:
        """The results that decide a sign change between a and b: :meth:`exact` at each. Where
        the exact result holds its check at a but not at b (b starts a quiet run), the test
        compares the exact method at a with the cheap one at b, and the change's trial points
        try the exact method first, taking the cheap result only where the exact one fails its
        check (not counted as checks). Otherwise the quiet run would locate a change of the
        exact method's values on the cheap ones: on clutch_and_gear's branch 6 at Omega
        0.67317, Hill gave |mu| 1.016 at a (shooting 1.011) and the orbit monodromy 0.998;
        the cheap values at both ends hid the doubling, and the cheap ones at the trial
        points located it at a, a sign change without a critical multiplier."""
        data_a, data_b = self.exact(a), self.exact(b)
        self._trials_exact = self._is_exact(data_a) and not self._is_exact(data_b)
        return data_a, data_b
