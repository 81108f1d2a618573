"""The four guidance policies behind one interface.

- ``none``: tracking only, obstacle-blind (the control case): maximise (12).
- ``penalty``: (15)-(16), ``f_H = log f_tracking - alpha * sum_i f_obstacle(p_i)``.
- ``hierarchical``: (17)-(19), escape while the collision cone holds the velocity,
  track otherwise.
- ``constrained`` (ours): maximise (12) subject to every predicted waypoint staying
  outside every danger zone grown by a margin; hierarchical escape when infeasible.

Every policy returns a :class:`~companion.types.Decision` whose control is within
the vehicle limits; the plan it returns warm-starts the next decision.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from companion.guidance.problem import DecisionProblem, ZoneTrack, _ratio
from companion.maths.adjoint import Path, backward
from companion.types import Control, Decision, FloatArray

TRACK, AVOID = "TRACK", "AVOID"


def _as_decision(
    z: FloatArray, problem: DecisionProblem, mode: str, objective: float, threats: tuple[int, ...]
) -> Decision:
    h = problem.horizon
    lim = problem.limits
    a = float(np.clip(np.nan_to_num(z[0]), -lim.accel_max, lim.accel_max))
    phi = float(np.clip(np.nan_to_num(z[h]), -lim.bank_max, lim.bank_max))
    plan = np.vstack([z[:h], z[h:]])
    return Decision(Control(a, phi), mode, objective, plan, threats)


def candidate_starts(problem: DecisionProblem, warm: FloatArray | None) -> list[FloatArray]:
    """Warm start (the previous plan shifted by one) plus manoeuvre primitives.

    The primitives (hold, full decelerate or accelerate, each with level flight, full
    or half bank either way) keep the local optimiser out of the poor basins the
    r^-6 objective has, e.g. when overtaking the target or with it behind the UAV.
    """
    h = problem.horizon
    lim = problem.limits
    starts = [] if warm is None else [np.clip(warm, *_bounds_arrays(problem))]
    for accel in (0.0, -lim.accel_max, lim.accel_max):
        for frac in (0.0, 1.0, -1.0, 0.5, -0.5):
            starts.append(np.concatenate([np.full(h, accel), np.full(h, frac * lim.bank_max)]))
    return starts


def _pick_starts(
    problem: DecisionProblem,
    warm: FloatArray | None,
    value: Callable[[FloatArray], float],
    count: int,
) -> list[FloatArray]:
    """The starts to refine: the warm start (the receding-horizon plan) always, then
    the best-scoring primitives, ``count`` in all, best first."""
    starts = candidate_starts(problem, warm)
    ranked = sorted(starts[1:] if warm is not None else starts, key=lambda z: -value(z))
    picked = ([starts[0]] if warm is not None else []) + ranked
    return sorted(picked[: max(1, count)], key=lambda z: -value(z))


def _bounds_arrays(problem: DecisionProblem) -> tuple[FloatArray, FloatArray]:
    b = np.array(problem.bounds)
    return b[:, 0], b[:, 1]


class Policy(ABC):
    """Chooses the controls of one decision problem."""

    name: str = ""

    #: Further starts are refined only if they begin within this much of the first
    #: start's refined log objective (a factor e^2 of information).
    skip_margin: float = 2.0

    def __init__(self, *, starts: int = 2, max_iter: int = 30) -> None:
        self.starts = starts
        self.max_iter = max_iter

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
    ) -> tuple[FloatArray, float]:
        """Bounded SLSQP with the analytic gradient from the best few starts.

        SLSQP's dense BFGS model converges in far fewer iterations than L-BFGS-B on
        these 2H-variable problems (measured: to within 1e-4 of the baseline's
        objective 83 % of the time vs 23 % at the same cost, benchmarks/decision_time.py).
        The search runs on controls scaled to [-1, 1] by their limits: acceleration
        (m/s^2) and bank (rad) differ in scale and sensitivity by an order of magnitude.
        Returns (z, value).
        """
        scored = _pick_starts(problem, warm, value, self.starts)
        best_z, best_v = scored[0], value(scored[0])
        scale = _bounds_arrays(problem)[1]

        def scaled(u: FloatArray) -> tuple[float, FloatArray]:
            v, g = fun_and_grad(u * scale)
            return -v, -g * scale

        for k, z0 in enumerate(scored):
            if k > 0 and value(z0) < best_v - self.skip_margin:
                continue  # a start this far below the refined optimum rarely overtakes it
            res = minimize(
                scaled,
                z0 / scale,
                jac=True,
                method="SLSQP",
                bounds=[(-1.0, 1.0)] * len(scale),
                options={"maxiter": self.iterations(problem), "ftol": 1e-9},
            )
            v = -float(res.fun)
            if np.all(np.isfinite(res.x)) and v > best_v:
                best_z, best_v = res.x * scale, v
        return np.asarray(best_z, dtype=float), best_v


def _neg(vg: tuple[float, FloatArray]) -> tuple[float, FloatArray]:
    return -vg[0], -vg[1]


class TrackingPolicy(Policy):
    """``none``: maximise accumulated Fisher information (12), blind to obstacles."""

    name = "none"

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        z, v = self._maximise(
            problem, warm, problem.tracking, problem.tracking_value
        )
        threats = tuple(zt.zone.zone_id for _, zt in problem.threats())
        return _as_decision(z, problem, TRACK, v, threats)


@dataclass(frozen=True, slots=True)
class PenaltyParams:
    """Tuning of (16), documented in docs/algorithm.md.

    ``f_obstacle = C1 * (1 - ((d - r_danger)/scale)^6)`` while the waypoint's velocity
    is in the cone and ``0 < d - r_danger < scale``; inside the danger zone
    ``C2 + (r_danger - d)/scale`` (the slope gives the optimiser a way out);
    0 otherwise. ``alpha`` weighs it against log f_tracking.
    """

    alpha: float = 16.0
    c1: float = 1.0
    c2: float = 4.0
    scale: float = 100.0


class PenaltyPolicy(Policy):
    """``penalty``: (15)-(16) evaluated at every predicted waypoint of the horizon."""

    name = "penalty"

    def __init__(self, params: PenaltyParams | None = None, **kw: int) -> None:
        super().__init__(**kw)
        self.params = params or PenaltyParams()

    def penalty(
        self, problem: DecisionProblem, path: Path
    ) -> tuple[float, list[float], list[float]]:
        """sum_i f_obstacle(p_i) over waypoints 2..H+1 and zones, and its position adjoints.

        The distance to an ellipse's boundary is the first-order (Sampson)
        approximation ``(rho - 1) / |grad rho|``, exact for circles. The cone gate
        of (16) is piecewise constant in the controls and carries no gradient.
        """
        prm = self.params
        h = problem.horizon
        px, py, v, cs, sn = path.px, path.py, path.v, path.cos, path.sin
        pxb = [0.0] * (h + 2)
        pyb = [0.0] * (h + 2)
        total = 0.0
        for zt in problem.zones:
            (a00, a01), (a10, a11) = zt.danger_map.tolist()
            cen = zt.centres.tolist()
            vzn, vze = zt.zone.vel_north, zt.zone.vel_east
            for i in range(2, h + 2):
                rx = px[i] - cen[i][0]
                ry = py[i] - cen[i][1]
                qx = a00 * rx + a01 * ry
                qy = a10 * rx + a11 * ry
                rho = max(math.hypot(qx, qy), 1e-9)
                gx = (a00 * qx + a10 * qy) / rho
                gy = (a01 * qx + a11 * qy) / rho
                gn = max(math.hypot(gx, gy), 1e-12)
                d = (rho - 1.0) / gn
                if d <= 0.0:
                    total += prm.c2 - d / prm.scale
                    coef = -1.0 / prm.scale
                elif d < prm.scale:
                    j = min(i, h)
                    vx = v[j] * cs[j] - vzn
                    vy = v[j] * sn[j] - vze
                    wx = a00 * vx + a01 * vy
                    wy = a10 * vx + a11 * vy
                    closing = -(qx * wx + qy * wy)  # (obstacle - UAV) . v_rel, circle frame
                    speed = math.hypot(wx, wy)
                    if not (closing > 0.0 and speed > 1e-12
                            and closing / (rho * speed) > math.sqrt(1.0 - 1.0 / (rho * rho))):
                        continue
                    x = d / prm.scale
                    total += prm.c1 * (1.0 - x**6)
                    coef = -6.0 * prm.c1 * x**5 / prm.scale
                else:
                    continue
                pxb[i] += coef * gx / gn
                pyb[i] += coef * gy / gn
        return total, pxb, pyb

    def objective(self, problem: DecisionProblem, z: FloatArray) -> tuple[float, FloatArray]:
        """f_H of (15) and its gradient."""
        path = problem.path(z)
        f, txb, tyb = problem.information(path)
        pen, pxb, pyb = self.penalty(problem, path)
        alpha = self.params.alpha
        xb = [t - alpha * p for t, p in zip(txb, pxb, strict=True)]
        yb = [t - alpha * p for t, p in zip(tyb, pyb, strict=True)]
        return f - alpha * pen, np.asarray(backward(path, xb, yb))

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        z, v = self._maximise(
            problem,
            warm,
            lambda z: self.objective(problem, z),
            lambda z: self.objective(problem, z)[0],
        )
        threats = tuple(zt.zone.zone_id for _, zt in problem.threats())
        return _as_decision(z, problem, AVOID if threats else TRACK, v, threats)


def escape_control(
    problem: DecisionProblem, threat: ZoneTrack, n_accel: int = 7, n_bank: int = 41
) -> tuple[FloatArray, float]:
    """(17)-(19): the u_0 maximising the distance of p_2 from the threat's centre at t+2T.

    A dense grid over the bounded (a, phi) box: the problem has two variables and is
    cheap to enumerate exactly, with no local optima to fall into. For an ellipse the
    distance is measured in its unit-circle frame (the same ordering near the zone).
    Returns the packed plan (u_0 then level flight) and the achieved distance.
    """
    s = problem.uav
    lim = problem.limits
    dt = problem.dt
    a = np.linspace(-lim.accel_max, lim.accel_max, n_accel)[:, None]
    phi = np.linspace(-lim.bank_max, lim.bank_max, n_bank)[None, :]
    v0 = max(s.speed, 1e-3)
    v1 = np.clip(v0 + a * dt, lim.speed_min, lim.speed_max)
    th1 = s.course + 9.80665 * dt * np.tan(phi) / v0
    x2 = s.north + v0 * dt * math.cos(s.course) + v1 * dt * np.cos(th1)
    y2 = s.east + v0 * dt * math.sin(s.course) + v1 * dt * np.sin(th1)
    rel = np.stack([x2 - threat.centres[2][0], y2 - threat.centres[2][1]], axis=-1)
    if threat.zone.is_circle:
        dist = np.hypot(rel[..., 0], rel[..., 1])
    else:
        dist = np.linalg.norm(rel @ threat.danger_map.T, axis=-1) * threat.zone.r_danger
    k = int(np.argmax(dist))
    ia, ib = np.unravel_index(k, dist.shape)
    h = problem.horizon
    z = np.zeros(2 * h)
    z[0] = float(a[ia, 0])
    z[h] = float(phi[0, ib])
    return z, float(dist[ia, ib])


class HierarchicalPolicy(Policy):
    """``hierarchical``: reactive escape (17)-(19) while in a cone, else tracking (12)."""

    name = "hierarchical"

    def __init__(self, **kw: int) -> None:
        super().__init__(**kw)
        self._tracker = TrackingPolicy(**kw)

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        threats = problem.threats()
        if threats:
            z, dist = escape_control(problem, threats[0][1])
            ids = tuple(zt.zone.zone_id for _, zt in threats)
            return _as_decision(z, problem, AVOID, dist, ids)
        return self._tracker.decide(problem, warm)


@dataclass(frozen=True, slots=True)
class ConstrainedParams:
    """``margin``: metres added to every danger boundary in the constraints."""

    margin: float = 15.0
    tolerance: float = 1e-4  # accepted constraint violation (normalised radius units)


class ConstrainedPolicy(Policy):
    """``constrained``: (12) subject to ``|A_z (p_i - c_z,i)| >= 1`` for every waypoint
    i = 2..H+1 and zone z (danger ellipse grown by the margin), by SLSQP with analytic
    gradients; hierarchical escape when no feasible plan is found."""

    name = "constrained"

    def __init__(self, params: ConstrainedParams | None = None, **kw: int) -> None:
        super().__init__(**kw)
        self.params = params or ConstrainedParams()
        self._tracker = TrackingPolicy(**kw)

    def _relevant(self, problem: DecisionProblem) -> list[ZoneTrack]:
        """Zones a plan could reach within the horizon (others cannot bind).

        The UAV and a moving zone close at most at ``speed_max + |v_zone|``.
        """
        steps = problem.dt * (problem.horizon + 1)
        out = []
        for zt in problem.zones:
            reach = (problem.limits.speed_max + float(np.hypot(*zt.zone.velocity))) * steps
            rho = zt.normalized_radius(problem.uav.position[None, :], self.params.margin)[0]
            # (rho - 1) * semi-minor axis bounds the distance to the boundary from below.
            minor = (zt.zone.r_danger + self.params.margin) * _ratio(zt.zone)
            if (rho - 1.0) * minor <= reach:
                out.append(zt)
        return out

    def constraints(
        self, problem: DecisionProblem, zones: list[ZoneTrack], z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Constraint values (>= 0 feasible) and their Jacobian, for waypoints 2..H+1."""
        ro = problem.rollout(z)
        assert ro.d_positions is not None
        vals = []
        jacs = []
        for zt in zones:
            amat = _grown(zt, self.params.margin)
            rel = ro.positions[2:] - zt.centres[2:]
            p = rel @ amat.T
            rho = np.linalg.norm(p, axis=-1)
            vals.append(rho - 1.0)
            g_pos = (p @ amat) / np.maximum(rho, 1e-9)[:, None]  # d rho / d p_i
            jacs.append(np.einsum("id,idn->in", g_pos, ro.d_positions[2:]))
        return np.concatenate(vals), np.vstack(jacs)

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        zones = self._relevant(problem)
        if not zones:
            return self._tracker.decide(problem, warm)
        threats_now = problem.threats()
        ids = tuple(zt.zone.zone_id for _, zt in threats_now)
        starts = candidate_starts(problem, warm)
        # Prefer feasible starts, then objective.
        def score(z: FloatArray) -> tuple[float, float]:
            c, _ = self.constraints(problem, zones, z)
            return (min(0.0, float(c.min())), problem.tracking_value(z))

        ranked = sorted(starts, key=score, reverse=True)[: self.starts]
        best: tuple[float, FloatArray] | None = None
        cons = {
            "type": "ineq",
            "fun": lambda z: self.constraints(problem, zones, z)[0],
            "jac": lambda z: self.constraints(problem, zones, z)[1],
        }
        for z0 in ranked:
            res = minimize(
                lambda z: _neg(problem.tracking(z)),
                z0,
                jac=True,
                method="SLSQP",
                bounds=problem.bounds,
                constraints=[cons],
                options={"maxiter": 2 * self.iterations(problem), "ftol": 1e-6},
            )
            x = np.clip(res.x, *_bounds_arrays(problem))
            if not np.all(np.isfinite(x)):
                continue
            c, _ = self.constraints(problem, zones, x)
            if float(c.min()) < -self.params.tolerance:
                continue
            v = problem.tracking_value(x)
            if best is None or v > best[0]:
                best = (v, x)
        if best is None:
            # Infeasible within the horizon: escape from the nearest threatening zone.
            threat = threats_now[0][1] if threats_now else _nearest(problem, zones)
            z, dist = escape_control(problem, threat)
            return _as_decision(z, problem, AVOID, dist, ids or (threat.zone.zone_id,))
        mode = AVOID if ids else TRACK
        return _as_decision(best[1], problem, mode, best[0], ids)


def _grown(zt: ZoneTrack, margin: float) -> FloatArray:
    from companion.guidance.problem import _grown_map

    return _grown_map(zt.zone, margin)


def _nearest(problem: DecisionProblem, zones: list[ZoneTrack]) -> ZoneTrack:
    pos = problem.uav.position[None, :]
    return min(zones, key=lambda zt: float(zt.normalized_radius(pos)[0]))


POLICIES: dict[str, type[Policy]] = {
    "none": TrackingPolicy,
    "penalty": PenaltyPolicy,
    "hierarchical": HierarchicalPolicy,
    "constrained": ConstrainedPolicy,
}
