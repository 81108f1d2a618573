"""What every policy shares: the :class:`Policy` interface, the registry helper, the
candidate starts and the bounded SLSQP maximiser.

Every policy returns a :class:`~companion.types.Decision` whose control is within
the vehicle limits; the plan it returns warm-starts the next decision.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from companion.guidance.policies.escape import ESCAPES
from companion.guidance.problem import AvoidanceProblem, DecisionProblem, ZoneTrack
from companion.guidance.settings import GuidanceFields
from companion.guidance.solvers import BOX_SOLVERS, SolverName
from companion.maths import kernels
from companion.maths.kernels.box_sqp import maximise
from companion.types import Control, Decision, FloatArray, Mode

#: A problem's objective as the compiled kernels take it: ``state``, zone ``centres``
#: and ``maps`` (:mod:`companion.maths.kernels`).
KernelArrays = tuple[FloatArray, FloatArray, FloatArray]

_DEFAULTS = GuidanceFields()
#: The compiled search stops where the projected gradient (wrt the controls scaled to
#: [-1, 1]) is below this: a KKT point to well within what the objective can tell.
GTOL = 1e-6
#: ... and where a step improves the minimised -log f by less than this.
FTOL = 1e-9


class Policy(ABC):
    """Chooses the controls of one decision problem.

    A subclass names itself (``name``, the field config's ``guidance.policy``), says
    what it does in a few words (``summary``, for the docs) and, if it has settings,
    declares them as a :func:`~companion.types.section` class ``Params``: that class
    is the field config's ``guidance.<name>`` section and what ``__init__`` receives.
    ``escape_name`` is the escape (:data:`~companion.guidance.policies.escape.ESCAPES`)
    it and the lost-target avoidance use. ``solver`` is the box-bounded local optimiser
    (:data:`~companion.guidance.solvers.BOX_SOLVERS`, ``guidance.solver``).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    Params: ClassVar[type[Any] | None] = None

    #: Further starts are refined only if they begin within this much of the first
    #: start's refined log objective (a factor e^2 of information).
    skip_margin: ClassVar[float] = 2.0
    #: The same for the compiled search, where a refinement costs a tenth as much.
    compiled_skip_margin: ClassVar[float] = 2.0

    def __init__(
        self, params: Any = None, *, starts: int = _DEFAULTS.starts,
        max_iter: int = _DEFAULTS.max_iter, solver: SolverName = _DEFAULTS.solver,
    ) -> None:
        if solver not in BOX_SOLVERS:
            raise ValueError(f"unknown solver {solver!r} (one of {', '.join(BOX_SOLVERS)})")
        self.starts = starts
        self.max_iter = max_iter
        self.solver: SolverName = solver
        #: Search by the compiled kernels (``solver`` ``compiled`` and numba installed).
        self.compiled = solver == "compiled" and kernels.AVAILABLE
        self.escape_name = "two-step"

    def reset(self) -> None:  # noqa: B027 - most policies keep no state
        """Forget any state kept between decisions (a new track, a rebooted autopilot)."""

    def escape(self, problem: AvoidanceProblem,
               threats: Sequence[ZoneTrack]) -> tuple[FloatArray, float]:
        """This policy's escape: (packed plan, value) for ``threats``, most imminent first."""
        return ESCAPES[self.escape_name](problem, threats)

    def iterations(self, problem: DecisionProblem) -> int:
        """SLSQP's iteration cap: ``max_iter`` (tuned at H = 5), growing with the 2H
        variables of a longer horizon (6 per step), whichever is larger."""
        return max(self.max_iter, 6 * problem.horizon)

    @abstractmethod
    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        """The decision for ``problem``; ``warm`` is the previous plan shifted (packed z)."""

    def _maximise(
        self,
        problem: DecisionProblem,
        warm: FloatArray | None,
        fun_and_grad: Callable[[FloatArray], tuple[float, FloatArray]],
        value: Callable[[FloatArray], float],
        kernel: KernelArrays | None = None,
    ) -> tuple[FloatArray, float]:
        """The box-bounded solver (``self.solver``) with the analytic gradient from the
        best few starts.

        A dense BFGS model (SLSQP's, or box-sqp's) converges in far fewer
        iterations than L-BFGS-B on these 2H-variable problems (see docs/results.md).
        The search runs on controls scaled to [-1, 1] by their limits: acceleration
        (m/s^2) and bank (rad) differ in scale and sensitivity by an order of magnitude.
        Returns (z, value).

        With ``kernel`` (the objective as the kernels' ``state``, zone ``centres`` and
        ``maps``, from a ``compiled`` policy), the whole search runs in one compiled call
        (:func:`~companion.maths.kernels.box_sqp.maximise`: the same starts, box-SQP), with
        half as many iterations again, which cost far less there (see docs/results.md).
        """
        if kernel is not None:
            lower, scale = bounds_arrays(problem)
            lim = problem.limits
            prims = primitives(problem.horizon, lim.accel_max, lim.bank_max)
            # a writable copy: numba types a read-only array apart (another compile)
            starts = (prims.copy() if warm is None
                      else np.vstack([np.clip(warm, lower, scale), prims]))
            z, v = maximise(starts, warm is not None, self.starts,
                            self.compiled_skip_margin, scale, kernel[0],
                            problem.target_positions, kernel[1], kernel[2],
                            3 * self.iterations(problem) // 2, FTOL, GTOL)
            return np.asarray(z, dtype=float), float(v)
        scored = scored_starts(problem, warm, value, self.starts)
        best_z, best_v = scored[0]
        scale = bounds_arrays(problem)[1]
        ones = np.ones_like(scale)
        solve = BOX_SOLVERS[self.solver]

        def scaled(u: FloatArray) -> tuple[float, FloatArray]:
            v, g = fun_and_grad(u * scale)
            return -v, -g * scale

        for k, (z0, v0) in enumerate(scored):
            if k > 0 and v0 < best_v - self.skip_margin:
                continue  # a start this far below the refined optimum rarely overtakes it
            res = solve(scaled, z0 / scale, -ones, ones, max_iter=self.iterations(problem),
                        ftol=1e-9)
            v = -res.fun
            if np.all(np.isfinite(res.x)) and v > best_v:
                best_z, best_v = res.x * scale, v
        return np.asarray(best_z, dtype=float), best_v


def registry(*policies: type[Policy]) -> dict[str, type[Policy]]:
    """The policies by name, in the given order (the order the docs list them)."""
    out: dict[str, type[Policy]] = {}
    for cls in policies:
        if not cls.name or cls.name in out:
            raise ValueError(f"policy {cls.__name__} needs a unique name, has {cls.name!r}")
        out[cls.name] = cls
    return out


def as_decision(
    z: FloatArray, problem: AvoidanceProblem, mode: Mode, objective: float,
    threats: tuple[int, ...],
) -> Decision:
    """The decision for the packed plan ``z``: its first control, clamped to the limits."""
    h = problem.horizon
    lim = problem.limits
    a = float(np.clip(np.nan_to_num(z[0]), -lim.accel_max, lim.accel_max))
    phi = float(np.clip(np.nan_to_num(z[h]), -lim.bank_max, lim.bank_max))
    plan = np.vstack([z[:h], z[h:]])
    return Decision(Control(a, phi), mode, objective, plan, threats)


def threat_ids(problem: AvoidanceProblem) -> tuple[int, ...]:
    """Ids of the zones whose collision cone holds the velocity, most imminent first."""
    return tuple(zt.zone.zone_id for _, zt in problem.threats())


def candidate_starts(problem: DecisionProblem, warm: FloatArray | None) -> list[FloatArray]:
    """Warm start (the previous plan shifted by one) plus manoeuvre primitives.

    The primitives (hold, full decelerate or accelerate, each with level flight, full
    or half bank either way) keep the local optimiser out of the poor basins the
    r^-6 objective has, e.g. when overtaking the target or with it behind the UAV.
    """
    lim = problem.limits
    prims = list(primitives(problem.horizon, lim.accel_max, lim.bank_max))
    return prims if warm is None else [np.clip(warm, *bounds_arrays(problem)), *prims]


@lru_cache(maxsize=16)
def primitives(horizon: int, accel_max: float, bank_max: float) -> FloatArray:
    """The manoeuvre primitives of :func:`candidate_starts`, one per row (read-only):
    hold, full deceleration, full acceleration, each with level flight, full and half
    bank either way."""
    rows = [np.concatenate([np.full(horizon, accel), np.full(horizon, frac * bank_max)])
            for accel in (0.0, -accel_max, accel_max) for frac in (0.0, 1.0, -1.0, 0.5, -0.5)]
    out = np.array(rows)
    out.setflags(write=False)
    return out


def pick_starts(
    problem: DecisionProblem,
    warm: FloatArray | None,
    value: Callable[[FloatArray], float],
    count: int,
) -> list[FloatArray]:
    """The starts to refine: the warm start (the receding-horizon plan) always, then
    the best-scoring primitives, ``count`` in all, best first."""
    return [z for z, _ in scored_starts(problem, warm, value, count)]


def scored_starts(
    problem: DecisionProblem,
    warm: FloatArray | None,
    value: Callable[[FloatArray], float],
    count: int,
) -> list[tuple[FloatArray, float]]:
    """:func:`pick_starts` with each start's value, every candidate evaluated once."""
    starts = candidate_starts(problem, warm)
    scored = [(z, value(z)) for z in starts]
    ranked = sorted(scored[1:] if warm is not None else scored, key=lambda zv: -zv[1])
    picked = ([scored[0]] if warm is not None else []) + ranked
    return sorted(picked[: max(1, count)], key=lambda zv: -zv[1])


def bounds_arrays(problem: AvoidanceProblem) -> tuple[FloatArray, FloatArray]:
    """Lower and upper bounds of the packed controls."""
    b = np.array(problem.bounds)
    return np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1])
