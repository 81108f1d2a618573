"""The compiled kernels of the decision (companion/maths/kernels/) against their Python
originals: the objective and its gradient (adjoint.py, PenaltyPolicy), the exact model's
constraints (ConstrainedPolicy), the box-QP/SQP search, and the fallback without numba
(the QPs inside the searches: test_kernel_qps.py).

Every comparison first asserts the compiled path really ran (``problem.compiled``,
``policy.compiled``), so a silent fallback cannot pass as agreement.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator, Sequence

import numpy as np
import pytest
from scipy.optimize import minimize

from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, make_policy
from companion.guidance.policies import (
    ConstrainedParams,
    ConstrainedPolicy,
    PenaltyParams,
    PenaltyPolicy,
)
from companion.guidance.policies import base as policy_base
from companion.guidance.policies.escape import clearances
from companion.guidance.problem import DecisionProblem, build_problem
from companion.guidance.settings import Objective
from companion.maths import kernels
from companion.maths.trajectory import Model, Wind
from companion.testing.numeric import central_gradient
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Decision, FloatArray, TargetEstimate, UAVState, Zone
from sim_autopilot.testing.processes import child_env

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

H = 5
NORTH = UAVState(0.0, 0.0, 20.0, 0.0)
#: A belief whose position block is correlated (a non-zero g12 in the ``belief`` prior).
COV = np.array([[30.0, 5.0, 0.0, 0.0], [5.0, 20.0, 0.0, 0.0],
                [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0]])
TARGET = TargetEstimate(0.0, np.array([100.0, 300.0, 3.0, -2.0]), COV)
WINDS: list[Wind] = [(0.0, 0.0), (4.0, -3.0)]
MODELS: list[Model] = ["paper", "exact"]
PENALTY = PenaltyParams(alpha=4.0, c1=1.0, c2=4.0, scale=150.0)
MARGIN = 10.0
#: Zones on the north-bound UAV's path: waypoints 2..6 (40-120 m north) fall inside the
#: grown danger zones and in the cone band before them.
CIRCLE = Zone(1, 110.0, 10.0, 20.0, 40.0)
ELLIPSE = Zone(2, 170.0, 40.0, 25.0, 60.0, vel_north=-6.0, vel_east=-4.0, minor_ratio=0.5,
               orientation=0.7)
ZONE_SETS: dict[str, list[Zone]] = {"none": [], "circle": [CIRCLE], "moving ellipse": [ELLIPSE],
                                    "both": [CIRCLE, ELLIPSE]}


def make(model: Model = "paper", wind: Wind = (0.0, 0.0), *, height: float = 0.0,
         objective: Objective = "d-optimal", zones: Sequence[Zone] = (),
         compiled: bool = True, uav: UAVState = NORTH,
         target: TargetEstimate = TARGET) -> DecisionProblem:
    """The decision problem of the tests: H = 5, dt = 1 s, margin 10 m."""
    problem = build_problem(0.0, uav, target, list(zones), dt=1.0, horizon=H, limits=LIM,
                            radar=RadarModel(), margin=MARGIN, objective=objective,
                            model=model, wind=wind, height=height, compiled=compiled)
    assert problem.compiled is compiled  # the compiled side really is compiled
    return problem


def controls(seed: int, count: int = 12) -> Iterator[FloatArray]:
    """Random controls within the limits, then ones that drive the speed into each
    limit (full acceleration or deceleration held: 20 m/s clamps at 30 and 12)."""
    rng = np.random.default_rng(seed)
    hi = np.array([LIM.accel_max] * H + [LIM.bank_max] * H)
    for _ in range(count):
        yield rng.uniform(-hi, hi)
    for accel in (LIM.accel_max, -LIM.accel_max):
        yield np.concatenate([np.full(H, accel), rng.uniform(-LIM.bank_max, LIM.bank_max, H)])


def assert_close(got: float | FloatArray, want: float | FloatArray, rel: float = 1e-9) -> None:
    """Equal to ``rel`` of the larger of 1 and the reference's magnitude."""
    want_a = np.asarray(want, dtype=float)
    atol = rel * max(1.0, float(np.max(np.abs(want_a), initial=0.0)))
    np.testing.assert_allclose(got, want_a, rtol=rel, atol=atol)


def compiled_penalised(policy: PenaltyPolicy, problem: DecisionProblem
                       ) -> Callable[[FloatArray, bool], tuple[float, FloatArray]]:
    """f_H by :func:`kernels.objective.objective` on the arrays ``policy.kernel`` packs."""
    packed = policy.kernel(problem)
    assert packed is not None
    state, centres, maps = packed
    assert maps.shape[0] == len(problem.zones)

    def fun(z: FloatArray, want_grad: bool = True) -> tuple[float, FloatArray]:
        grad = np.full(z.size, np.nan)
        val = kernels.objective.objective(z, state, problem.target_positions, centres, maps,
                                          grad, want_grad)
        return float(val), grad
    return fun


def branches(policy: PenaltyPolicy, problem: DecisionProblem, z: FloatArray) -> set[str]:
    """Which pieces of f_obstacle (16) the waypoints of ``z`` fall in (Python shapes)."""
    path = problem.path(z)
    out = set()
    for zt in problem.zones:
        for i in range(2, H + 2):
            rx, ry = path.px[i] - zt.centres[i][0], path.py[i] - zt.centres[i][1]
            d = zt.shape.approx_distance(rx, ry)[0]
            vn, ve = path.velocity(min(i, H))
            if d <= 0.0:
                out.add("inside")
            elif d < policy.params.scale:
                cone = zt.shape.closing_in_cone(rx, ry, vn - zt.zone.vel_north,
                                                ve - zt.zone.vel_east)
                out.add("cone" if cone else "band, out of cone")
    return out


def clamps(problem: DecisionProblem, z: FloatArray) -> bool:
    """Whether the rollout of ``z`` reaches a speed limit."""
    return any(v in (LIM.speed_min, LIM.speed_max) for v in problem.path(z).v)


# ------------------------------------------------------------------ the objective
@pytest.mark.parametrize("objective", ["d-optimal", "a-optimal", "belief"])
@pytest.mark.parametrize("height", [0.0, 120.0])
@pytest.mark.parametrize("wind", WINDS)
@pytest.mark.parametrize("model", MODELS)
def test_tracking_objective_and_gradient_equal_the_python_passes(
        model: Model, wind: Wind, height: float, objective: Objective) -> None:
    """log f_tracking (12) (and its A-optimal / belief variants; planar and slant; in a
    wind; speed clamped or free) and its gradient by the kernel equal adjoint.py's."""
    fast = make(model, wind, height=height, objective=objective)
    slow = make(model, wind, height=height, objective=objective, compiled=False)
    if objective == "belief":
        assert fast.prior[1] != 0.0
    seen_clamp = False
    for z in controls(seed=len(model) + 7 * int(height) + 3 * len(objective)):
        val, grad = fast.tracking(z)
        ref, ref_grad = slow.tracking(z)
        assert_close(val, ref)
        assert_close(grad, ref_grad)
        assert_close(fast.tracking_value(z), ref)
        seen_clamp |= clamps(slow, z)
    assert seen_clamp


@pytest.mark.parametrize("zones", list(ZONE_SETS))
@pytest.mark.parametrize("wind", WINDS)
@pytest.mark.parametrize("model", MODELS)
def test_penalised_objective_and_gradient_equal_penalty_policy(model: Model, wind: Wind,
                                                               zones: str) -> None:
    """f_H (15)-(16) by the kernel equals PenaltyPolicy.objective/.value: no zone, a
    static circle, a moving ellipse and both, with waypoints inside the danger zones
    and in the cone band before them."""
    fast = make(model, wind, zones=ZONE_SETS[zones])
    slow = make(model, wind, zones=ZONE_SETS[zones], compiled=False)
    compiled = PenaltyPolicy(PENALTY, solver="compiled")
    python = PenaltyPolicy(PENALTY, solver="slsqp")
    fun = compiled_penalised(compiled, fast)
    seen: set[str] = set()
    rng = np.random.default_rng(11)
    bank = rng.uniform(-0.15, 0.15, (6, H))  # near-straight: through the zones
    near = [np.concatenate([rng.uniform(-1.0, 1.0, H), b]) for b in bank]
    for z in [*controls(seed=5), *near]:
        val, grad = fun(z, True)
        ref, ref_grad = python.objective(slow, z)
        assert_close(val, ref)
        assert_close(grad, ref_grad)
        assert_close(fun(z, False)[0], python.value(slow, z))
        seen |= branches(python, slow, z)
    if zones != "none":
        assert {"inside", "cone"} <= seen


@pytest.mark.parametrize("zones", ["none", "circle", "moving ellipse"])
@pytest.mark.parametrize("wind", WINDS)
@pytest.mark.parametrize("model", MODELS)
def test_compiled_gradient_matches_central_differences(model: Model, wind: Wind,
                                                       zones: str) -> None:
    """The kernel's reverse-mode gradient is the derivative of its own value (slant
    geometry, penalty and clamped speeds included)."""
    fast = make(model, wind, height=120.0, zones=ZONE_SETS[zones])
    fun = compiled_penalised(PenaltyPolicy(PENALTY, solver="compiled"), fast)
    for z in controls(seed=17, count=4):
        grad = fun(z, True)[1]
        fd = central_gradient(lambda u: fun(u, False)[0], z, step=1e-6)
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(fd).max()))


# ------------------------------------------------------------------ the constraints
@pytest.mark.parametrize("subpoints", [0, 4])
@pytest.mark.parametrize("wind", WINDS)
def test_exact_constraints_equal_constrained_policy(wind: Wind, subpoints: int) -> None:
    """exact_constraints' values and Jacobian (rows zone by zone: waypoints, then the
    arcs' points) equal ConstrainedPolicy.constraints' Python path, with moving zones
    and wind; and the Jacobian is the derivative of the values."""
    zones = [CIRCLE, ELLIPSE, Zone(3, 60.0, -80.0, 15.0, 30.0, vel_east=7.0)]
    fast = make("exact", wind, zones=zones)
    slow = make("exact", wind, zones=zones, compiled=False)
    params = ConstrainedParams(subpoints=subpoints)
    compiled = ConstrainedPolicy(params, solver="compiled")
    python = ConstrainedPolicy(params, solver="slsqp")
    assert compiled.compiled and not python.compiled
    fz, sz = list(fast.zones), list(slow.zones)
    assert compiled._kernel_zones(fast, fz) is not None  # the kernel serves these
    rows = len(zones) * (H + (H + 1) * subpoints)
    for k, z in enumerate(controls(seed=23, count=6)):
        compiled._memo = python._memo = None
        vals, jac = compiled.constraints(fast, fz, z)
        ref, ref_jac = python.constraints(slow, sz, z)
        assert vals.shape == (rows,) and jac.shape == (rows, 2 * H)
        assert_close(vals, ref)
        assert_close(jac, ref_jac)
        if k < 2:
            def values(u: FloatArray) -> FloatArray:
                compiled._memo = None
                return compiled.constraints(fast, fz, u)[0].copy()
            fd = np.column_stack([(values(z + e) - values(z - e)) / 2e-6
                                  for e in np.eye(2 * H) * 1e-6])
            np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7)


def test_start_clearances_equal_the_escape_clearances() -> None:
    """start_clearances (the constrained policy's ranking of its starts) is
    escape.clearances(...).min(axis=1) in the exact model, with wind and moving zones."""
    zones = [CIRCLE, ELLIPSE, Zone(3, 60.0, -80.0, 15.0, 30.0, vel_east=7.0)]
    for wind in WINDS:
        fast = make("exact", wind, zones=zones)
        policy = ConstrainedPolicy(ConstrainedParams(subpoints=4), solver="compiled")
        packed = policy._kernel_zones(fast, list(fast.zones))
        assert packed is not None
        starts = np.array(list(controls(seed=29, count=8)))
        got = kernels.constraints.start_clearances(starts, fast.kernel_state(), *packed, 4)
        want = clearances(fast, starts, 4, list(fast.zones)).min(axis=1)
        assert_close(got, want)
        assert got.min() < 0.0 < got.max()  # both feasible and infeasible starts seen


def test_constrained_sqp_reaches_slsqps_objective_feasibly() -> None:
    """From the same starts the compiled SQP's feasible plans are as good as SLSQP's
    (mean log objective within 1e-3, none worse by more than 0.05 at a feasible plan),
    and every plan it calls feasible keeps every constraint."""
    zones = [CIRCLE, ELLIPSE]
    problem = make("exact", (4.0, -3.0), zones=zones)
    policy = ConstrainedPolicy(ConstrainedParams(subpoints=4), solver="compiled")
    packed = policy._kernel_zones(problem, list(problem.zones))
    assert packed is not None
    lower, scale = policy_base.bounds_arrays(problem)
    ours, theirs = [], []
    for z0 in policy_base.candidate_starts(problem, None):
        u, fmin, ok = kernels.constrained_sqp.constrained_sqp(
            z0 / scale, scale, problem.kernel_state(), problem.target_positions, *packed, 4,
            120, 1e-6, 1e-4)
        policy._memo = None
        worst = float(policy.constraints(problem, list(problem.zones), u * scale)[0].min())
        assert ok == (worst >= -1e-4)
        assert fmin == pytest.approx(-problem.tracking_value(u * scale), abs=1e-9)
        cons = {"type": "ineq",
                "fun": lambda v: policy.constraints(problem, list(problem.zones), v * scale)[0],
                "jac": lambda v: policy.constraints(problem, list(problem.zones),
                                                    v * scale)[1] * scale}
        ref = minimize(lambda v: (-problem.tracking(v * scale)[0],
                                  -problem.tracking(v * scale)[1] * scale),
                       z0 / scale, jac=True, method="SLSQP", bounds=[(-1.0, 1.0)] * (2 * H),
                       constraints=[cons], options={"maxiter": 120, "ftol": 1e-6})
        policy._memo = None
        ref_ok = float(policy.constraints(problem, list(problem.zones),
                                          np.clip(ref.x * scale, lower, scale))[0].min())
        if ok and ref_ok >= -1e-4:
            ours.append(-fmin)
            theirs.append(-float(ref.fun))
    assert len(ours) >= 8
    diff = np.array(ours) - np.array(theirs)
    assert diff.mean() > -1e-3 and diff.min() > -0.05


# ------------------------------------------------------------------ the box solvers
def test_box_sqp_and_maximise_stay_finite_on_a_degenerate_problem() -> None:
    """With the target on the UAV's own path (r -> r_floor: the r^-6 objective's
    curvature spans many decades) the SQP and the whole search return finite plans
    within the box whose values are the objective's there."""
    on_path = TargetEstimate(0.0, np.array([40.0, 0.0, 20.0, 0.0]), COV)
    for model in MODELS:
        problem = make(model, target=on_path)
        state = problem.kernel_state()
        centres, maps = kernels.layout.empty_zones(H)
        scale = policy_base.bounds_arrays(problem)[1]
        for z0 in policy_base.candidate_starts(problem, None):
            u, fmin, _ = kernels.box_sqp.box_sqp(z0 / scale, scale, state,
                                                 problem.target_positions, centres, maps, 60,
                                                 1e-9, policy_base.GTOL)
            assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)
            assert math.isfinite(fmin)
            assert -fmin == pytest.approx(problem.tracking_value(u * scale), rel=1e-9)
        starts = np.array(policy_base.candidate_starts(problem, None))
        z, v = kernels.box_sqp.maximise(starts, False, 4, 2.0, scale, state,
                                        problem.target_positions, centres, maps, 60, 1e-9,
                                        policy_base.GTOL)
        assert np.all(np.isfinite(z)) and np.all(np.abs(z) <= scale + 1e-12)
        assert v == pytest.approx(problem.tracking_value(z), rel=1e-9)


# ------------------------------------------------------------------ real decisions
def plan_of(decision: Decision) -> FloatArray:
    """The decision's packed plan z, checked within the vehicle limits."""
    z = np.concatenate([decision.plan[0], decision.plan[1]])
    assert np.all(np.isfinite(z))
    assert np.all(np.abs(z[:H]) <= LIM.accel_max + 1e-12)
    assert np.all(np.abs(z[H:]) <= LIM.bank_max + 1e-12)
    return z


DECISIONS: list[tuple[str, str, Model, Wind, Objective, Sequence[Zone]]] = [
    ("box-solvers tracking", "none", "paper", (0.0, 0.0), "d-optimal", ()),
    ("exact in a wind", "none", "exact", (4.0, -3.0), "d-optimal", ()),
    ("a-optimal slant", "none", "paper", (0.0, 0.0), "a-optimal", ()),
    ("penalty, ellipse", "penalty", "exact", (4.0, -3.0), "d-optimal", (CIRCLE, ELLIPSE)),
]


@pytest.mark.parametrize(("case", "name", "model", "wind", "objective", "zones"), DECISIONS,
                         ids=[d[0] for d in DECISIONS])
def test_compiled_policy_is_no_worse_than_slsqp(
        monkeypatch: pytest.MonkeyPatch, case: str, name: str, model: Model, wind: Wind,
        objective: Objective, zones: Sequence[Zone]) -> None:
    """On real decisions the compiled search (one kernels.box_sqp.maximise call, no scipy)
    reaches SLSQP's objective (less 1e-6), within the limits, and reports its plan's
    true objective."""
    height = 120.0 if "slant" in case else 0.0
    uav, target = NORTH, TARGET
    if case == "box-solvers tracking":  # test_box_solvers.tracking_problem
        target = TargetEstimate(0.0, np.array([100.0, 300.0, 3.0, -2.0]), np.eye(4) * 25.0)
    fast = make(model, wind, height=height, objective=objective, zones=zones, uav=uav,
                target=target)
    slow = make(model, wind, height=height, objective=objective, zones=zones, uav=uav,
                target=target, compiled=False)
    params = {"penalty": PENALTY} if name == "penalty" else {}
    base = GuidanceConfig().with_guidance(policy=name, **params)
    compiled = make_policy(base.with_guidance(solver="compiled"))
    reference = make_policy(base.with_guidance(solver="slsqp"))
    assert compiled.compiled and not reference.compiled

    def value(z: FloatArray) -> float:
        if isinstance(reference, PenaltyPolicy):
            return reference.value(slow, z)
        return slow.tracking_value(z)

    def refuse(*args: object, **kw: object) -> None:
        raise AssertionError("the compiled policy called a scipy/numpy solver")

    got = reference.decide(slow)
    want = value(plan_of(got))
    for solver in list(policy_base.BOX_SOLVERS):
        monkeypatch.setitem(policy_base.BOX_SOLVERS, solver, refuse)
    decision = compiled.decide(fast)
    z = plan_of(decision)
    assert value(z) >= want - 1e-6
    assert decision.objective == pytest.approx(value(z), rel=1e-9, abs=1e-9)
    assert decision.control.accel == z[0] and decision.control.bank == z[H]


# ------------------------------------------------------------------ without numba
FALLBACK = """
import math, sys
{block}
import numpy as np
from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, make_policy
from companion.guidance.policies import base
from companion.guidance.problem import build_problem
from companion.guidance.solvers import BOX_SOLVERS, slsqp_box
from companion.maths import kernels
from companion.types import TargetEstimate, UAVState, VehicleLimits

assert kernels.AVAILABLE is False
assert BOX_SOLVERS["compiled"] is slsqp_box
policy = make_policy(GuidanceConfig().with_guidance(policy="none", solver="compiled"))
assert policy.compiled is False
used = []
def spy(*args, **kw):
    used.append(1)
    return slsqp_box(*args, **kw)
base.BOX_SOLVERS["compiled"] = spy
est = TargetEstimate(0.0, np.array([100.0, 300.0, 3.0, -2.0]), np.eye(4) * 25.0)
problem = build_problem(0.0, UAVState(0.0, 0.0, 20.0, 0.0), est, [], dt=1.0, horizon=5,
                        limits=VehicleLimits(12.0, 30.0, 3.0, math.radians(35.0)),
                        radar=RadarModel(), compiled=True)
assert problem.compiled is False
d = policy.decide(problem)
assert used, "the compiled solver name did not reach slsqp"
assert math.isfinite(d.objective) and np.all(np.isfinite(d.plan))
print("fallback ok")
"""


@pytest.mark.parametrize(("block", "no_jit"), [("", True),
                                               ('sys.modules["numba"] = None', False)],
                         ids=["FISHER_GUIDANCE_NO_JIT", "numba missing"])
def test_without_numba_the_compiled_setting_is_slsqp(block: str, no_jit: bool) -> None:
    """Without numba (or with FISHER_GUIDANCE_NO_JIT=1) nothing imports it, kernels
    report unavailable and solver ``compiled`` decides by SLSQP."""
    env = child_env()
    env.pop("FISHER_GUIDANCE_NO_JIT", None)
    if no_jit:
        env["FISHER_GUIDANCE_NO_JIT"] = "1"
    code = FALLBACK.format(block=block)
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env,
                         capture_output=True, text=True, timeout=60, check=False)
    assert res.returncode == 0, res.stderr
    assert "fallback ok" in res.stdout


def test_no_decision_compiles_after_warm_up() -> None:
    """warm_up builds every signature the policies call: deciding with each policy (cold
    and warm-started, without a zone, with a circle and a moving ellipse, in wind) adds
    none, so no decision ever waits for the compiler (a read-only or non-contiguous
    array would be a new signature)."""
    kernels.warm_up()
    dispatchers = {(mod.__name__, name): f for mod in kernels.MODULES
                   for name, f in vars(mod).items() if hasattr(f, "signatures")}
    before = {name: set(f.signatures) for name, f in dispatchers.items()}
    for policy in ("none", "penalty", "hierarchical", "constrained"):
        decider = make_policy(GuidanceConfig().with_guidance(policy=policy))
        for zones in ([], [CIRCLE], [ELLIPSE]):
            problem = make("exact", (4.0, -3.0), zones=zones)
            first = decider.decide(problem)
            decider.decide(problem, np.concatenate([first.plan[0], first.plan[1]]))
    after = {name: set(f.signatures) for name, f in dispatchers.items()}
    assert after == before
