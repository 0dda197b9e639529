"""Margins from uncertainty: what to add to the collision distance d of Eq. (14) and to the
balance margin d_b of Eq. (19) so that the true robot, not only its estimate, keeps h <= 0
(README, "Margins from uncertainty", derives the rule).

The controller sees an estimate: the pose's error has covariance Sigma_pose, the legs' sigma_legs;
the pose is `age` s old when the cycle runs and the command then holds for a period T. With
H = age + T, k the confidence (sigmas) and g = eta T the loop gain of a family's rows:

  collision  m_c = max over the near pairs (i, j) of k sigma_i + a_i H^2 / 2 + s w_ij / ((1 - s) eta_o)
             sigma_i^2 = lambda_max(J_i blockdiag(rho Sigma_pose, rho_legs sigma_legs^2 I) J_i^T),
             J_i = dp_i / dq (2 x 5) at the estimate
             a_i: circle i's acceleration bound under the held commands (circle_accelerations)
             w_ij: the push towards element j of circle i's velocity with the wheels locked
             (slip_margins); near: the pairs that can need their terms within H (near_pairs)
  balance    m_b = k sqrt(rho_legs(eta_b T)) G sigma_legs + C phi_dot^2 T^2 / 2
             G = sqrt((c + L)^2 + c^2), C = 2 c + L  (c: a leg's mass moment / total mass,
             L: the farthest wheel from its joint)
  rho(g, a) = g (1 + (1 - g) a) / ((2 - g) (1 - (1 - g) a)), a = exp(-T / correlation_time):
             the base follows velocity commands, which filter the pose's error;
  rho_legs(g) = (1 - g)^2 / (g (2 - g)): the legs follow position commands built on the
             measured angle (phi + T phi_dot), which pass its (white) error on.

s is the configured slip. The rates (v, theta_dot, phi_dot and the locked velocities) are those
of the commands (Rates: the recent ones and this cycle's). The first-order motion during `age`
needs no margin while eta H < 1/e (`delay_ok`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from mirrax_control import config as cfg
from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.world.segments import closest_offsets

DELAY_LIMIT = 1.0 / math.e  # eta H below this: the delayed VFI approaches without overshoot


@dataclass(frozen=True)
class UncertaintyParams:
    enable: bool
    confidence: float        # k: sigmas of the estimate error covered
    sigma_xy: float          # m: std of x and y when the pose source gives no covariance
    sigma_theta: float       # rad: std of yaw when the pose source gives no covariance
    sigma_legs: float        # rad: std of the measured leg angles (joint_states has no covariance)
    correlation_time: float  # s: of the estimate error; 0 white (a new error every sample)
    slip: float              # fraction of the wheel rates lost to slip (configured: unseen)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> UncertaintyParams:
        """From flattened 'uncertainty.*' parameters; ConfigError naming the key."""
        def num(key: str) -> float:
            return cfg.number(params, "uncertainty." + key, low=0.0)

        return cls(enable=cfg.flag(params, "uncertainty.enable"), confidence=num("confidence"),
                   sigma_xy=num("sigma_xy"), sigma_theta=num("sigma_theta"),
                   sigma_legs=num("sigma_legs"), correlation_time=num("correlation_time"),
                   slip=cfg.number(params, "uncertainty.slip", low=0.0, high=0.99))

    def pose_covariance(self, covariance: np.ndarray | None) -> np.ndarray:
        """The source's 3 x 3 [x, y, yaw] covariance, or the configured sigmas' (None: unknown)."""
        if covariance is not None:
            return covariance
        return np.diag([self.sigma_xy ** 2, self.sigma_xy ** 2, self.sigma_theta ** 2])


def correlation(period: float, correlation_time: float) -> float:
    """a = exp(-T / correlation_time), the error's correlation from one cycle to the next."""
    return math.exp(-period / correlation_time) if correlation_time > 0.0 else 0.0


def noise_gain(g: float, a: float) -> float:
    """rho: the variance of e filtered by y' = (1 - g) y + g e, over the variance of e, for an
    AR(1) error of correlation a (0 white, 1 a constant bias) and the loop gain g = eta T."""
    if not 0.0 < g <= 1.0:  # no VFI (g = 0) or an overshooting one (g > 1): the whole error
        return 1.0
    b = 1.0 - g
    return g * (1.0 + b * a) / ((2.0 - g) * (1.0 - b * a))


def injected_gain(g: float) -> float:
    """rho_legs: the variance of y' = (1 - g)(y + e) over that of a white e (a position command
    from the measured angle carries the measurement's error; the row takes back g of h a cycle)."""
    if not 0.0 < g <= 1.0:
        return 1.0
    return (1.0 - g) ** 2 / (g * (2.0 - g))


def delay_ok(eta: float, horizon: float) -> bool:
    """The first-order VFI row, applied H late, still approaches its boundary without crossing."""
    return eta * horizon < DELAY_LIMIT


class Rates(NamedTuple):
    """How fast the robot is commanded to move: base speed (m/s), |yaw rate|, |leg rates| (rad/s),
    and `locked`: for each command taken in, each circle's velocity if the wheels were locked
    while the legs turn at its rates (locked_circle_velocities: what slip s blends in),
    (k, n_c, 2) m/s (None: no command)."""

    v: float
    yaw: float
    legs: tuple[float, float]
    locked: np.ndarray | None = None

    @classmethod
    def of(cls, q_dot: np.ndarray, state: KinematicState | None = None) -> Rates:
        x, y, yaw, phi1, phi2 = (float(v) for v in q_dot)
        locked = None if state is None else locked_circle_velocities(state, q_dot[3:5])[None]
        return cls(math.hypot(x, y), abs(yaw), (abs(phi1), abs(phi2)), locked)

    def max(self, other: Rates) -> Rates:
        """Both commands' bounds: the larger rates, and both commands' locked velocities."""
        mine, theirs = self.locked, other.locked
        locked = mine if theirs is None else theirs if mine is None else np.concatenate([mine, theirs])
        return Rates(max(self.v, other.v), max(self.yaw, other.yaw),
                     (max(self.legs[0], other.legs[0]), max(self.legs[1], other.legs[1])), locked)


STILL = Rates(0.0, 0.0, (0.0, 0.0))


def locked_circle_velocities(state: KinematicState, leg_rates: np.ndarray) -> np.ndarray:
    """J_i q_dot_locked (n_c, 2): each circle's velocity when the legs turn at `leg_rates` and
    the wheels are locked (omega = 0: the base moves at -B^+ C phi_dot, B and C the wheel rows'
    base and leg columns of A). The mock's base under slip s moves at B^+((1 - s) omega -
    C phi_dot) = (1 - s) (commanded base rate) - s B^+ C phi_dot, so its q_dot is exactly
    (1 - s) q_dot_commanded + s q_dot_locked."""
    legs = np.asarray(leg_rates, dtype=float)
    base = -np.linalg.lstsq(state.a[:4, :3], state.a[:4, 3:5] @ legs, rcond=None)[0]
    return state.circles_jac @ np.concatenate([base, legs])


def q_covariance(pose_covariance: np.ndarray, sigma_legs: float) -> np.ndarray:
    """Sigma_q, (5, 5): the pose's [x, y, yaw] block and independent leg angles."""
    out = np.zeros((5, 5))
    out[:3, :3] = pose_covariance
    out[3, 3] = out[4, 4] = sigma_legs ** 2
    return out


def circle_sigmas(state: KinematicState, covariance_q: np.ndarray) -> np.ndarray:
    """sigma_i: the std of each circle centre's estimate in its worst direction, (n_c,)."""
    jac = state.circles_jac
    cov = jac @ covariance_q @ jac.transpose(0, 2, 1)  # (n_c, 2, 2)
    sxx, syy, sxy = cov[:, 0, 0], cov[:, 1, 1], cov[:, 0, 1]
    half_trace = 0.5 * (sxx + syy)
    lam = half_trace + np.sqrt(np.maximum(0.25 * (sxx - syy) ** 2 + sxy * sxy, 0.0))
    return np.sqrt(np.maximum(lam, 0.0))


def circle_accelerations(model: RobotModel, rates: Rates, state: KinematicState) -> np.ndarray:
    """a_i: a bound on each circle centre's acceleration while the wheel and leg rates of these
    commands hold (README, item 4). With p_i = x + R(theta) r_i, r_i = anchor_i + l_i d(phi):
    p_i'' = R [theta_dot S v + theta_dot^2 S^2 r_i + 2 theta_dot S r_i' + r_i''] + J_i,base v_b',
    and the base rate v_b = B^+ (omega - C phi_dot) changes only through B (C is constant:
    -l_k / r): v_b' = -B^+ B' v_b, row k of B' v_b bounded by |phi_dot_j| (|m_k| |v_wk| +
    |tan gamma_k| l_k |theta_dot|) / r (the roller direction m_k turns with its leg; v_wk the
    wheel's base-motion speed, <= v + |theta_dot| |p_k|)."""
    legs = np.array(rates.legs)
    leg_rate = np.where(model.circle_leg >= 0, legs[model.circle_leg_index], 0.0)
    lever = np.hypot(*model.circle_anchor.T) + model.circle_reach   # >= |r_i| in any fold
    reach = model.wheel_distance
    wheel_lever = np.hypot(*model.wheel_joint.T) + reach             # >= |p_k|
    wheel_speed = rates.v + rates.yaw * wheel_lever
    rows = legs[model.wheel_leg] * (np.sqrt(1.0 + model.tan_roller ** 2) * wheel_speed
                                    + np.abs(model.tan_roller) * reach * rates.yaw) / model.wheel_radius
    gain = np.linalg.norm(state.circles_jac[:, :, :3] @ np.linalg.pinv(state.a[:4, :3]), ord=2, axis=(1, 2))
    return (rates.yaw * rates.v + rates.yaw ** 2 * lever + 2.0 * rates.yaw * model.circle_reach * leg_rate
            + model.circle_reach * leg_rate ** 2 + gain * float(np.linalg.norm(rows)))


class Pairs(NamedTuple):
    """Each circle's gap to each obstacle circle and wall of the world beyond the configured
    collision_margin (n_c, n_e), m, and the unit direction from the element to the circle
    (n_c, n_e, 2): the direction in which the gap grows."""

    gaps: np.ndarray
    normals: np.ndarray

    @classmethod
    def of(cls, model: RobotModel, params: ControllerParams, state: KinematicState,
           obstacles: np.ndarray | None, walls: np.ndarray | None) -> Pairs:
        px, py = state.circles[:, 0], state.circles[:, 1]
        parts = []
        if obstacles is not None and len(obstacles):
            parts.append((px[:, None] - obstacles[:, 0], py[:, None] - obstacles[:, 1], obstacles[:, 2]))
        if walls is not None and len(walls):
            parts.append((*closest_offsets(px, py, walls), walls[:, 4]))
        if not parts:
            return cls(np.zeros((len(px), 0)), np.zeros((len(px), 0, 2)))
        dx, dy, size = (np.concatenate(v, axis=-1) for v in zip(*parts))
        dist = np.hypot(dx, dy)
        safe = np.where(dist > 0.0, dist, 1.0)
        gaps = dist - model.circle_radius[:, None] - size - params.collision_margin
        return cls(gaps, np.stack([dx / safe, dy / safe], axis=-1) * (dist > 0.0)[..., None])


class CollisionTerms(NamedTuple):
    """The collision margin's terms, m: for each circle (n_c,), k sigma_i (pose and leg noise)
    and a_i H^2 / 2 (the curvature of the motion over the pose's age and the period); for each
    circle and element (n_c, n_e), s w_ij / ((1 - s) eta_o) (slip), and `near`, the pairs whose
    terms count (near_pairs). Without a world (n_e = 1): w_i the locked speed, every circle."""

    noise: np.ndarray
    curvature: np.ndarray
    slip: np.ndarray
    near: np.ndarray

    @property
    def required(self) -> np.ndarray:
        """m_ij: what the gap of circle i to element j needs (n_c, n_e)."""
        return (self.noise + self.curvature)[:, None] + self.slip

    @property
    def margin(self) -> float:
        """m_c = max of m_ij over the near pairs (0 if none)."""
        return float(np.max(self.required[self.near], initial=0.0))


def near_pairs(required: np.ndarray, error: np.ndarray, gaps: np.ndarray, eta: float,
               horizon: float) -> np.ndarray:
    """The pairs that can need their m_ij within the horizon H: estimated gap g_ij with
    (1 - eta_o H) g_ij < 2 m_ij + E_i, E_i = k sigma_i of the raw estimate (all when
    eta_o H >= 1). A farther pair keeps its true gap above m_ij over H: the true gap is
    >= g_ij - E_i, and it closes in at most by eta_o g_ij H (its row) + s w_ij H (slip) +
    a_i H^2 / 2 (curvature), where s w_ij H + a_i H^2 / 2 <= m_ij for H <= 1 / ((1 - s) eta_o).
    Re-checked every cycle, it joins before it needs its m_ij."""
    if eta * horizon >= 1.0:
        return np.ones(gaps.shape, dtype=bool)
    return (1.0 - eta * horizon) * gaps < 2.0 * required + error[:, None]


def collision_terms(model: RobotModel, params: ControllerParams, unc: UncertaintyParams,
                    state: KinematicState, pose_covariance: np.ndarray | None, age: float,
                    rates: Rates, pairs: Pairs | None = None, predicted: bool = False) -> CollisionTerms:
    """The terms at the estimate `state`, for the world's `pairs` (None: no world known, every
    circle counts with its slip in any direction). `predicted`: the estimate is the measurement
    moved on to now by the commands since its stamp (latency compensation), so the curvature
    spans the period only, and slip adds the prediction's error (prediction_error)."""
    g = params.eta_collision * params.dt
    base = noise_gain(g, correlation(params.dt, unc.correlation_time))
    cov = q_covariance(base * unc.pose_covariance(pose_covariance),
                       math.sqrt(injected_gain(g)) * unc.sigma_legs)
    horizon = age + params.dt
    noise = unc.confidence * circle_sigmas(state, cov)
    accel = circle_accelerations(model, rates, state)
    curvature = 0.5 * accel * (params.dt if predicted else horizon) ** 2
    slip = slip_margins(params, unc, rates, None if pairs is None else pairs.normals, len(noise))
    if predicted:
        slip = slip + prediction_error(model, unc, rates, slip.shape, age)
    if pairs is None:
        return CollisionTerms(noise, curvature, slip, np.ones(slip.shape, dtype=bool))
    required = (noise + curvature)[:, None] + slip
    error = unc.confidence * circle_sigmas(state, q_covariance(unc.pose_covariance(pose_covariance),
                                                               unc.sigma_legs))
    return CollisionTerms(noise, curvature, slip,
                          near_pairs(required, error, pairs.gaps, params.eta_collision, horizon))


def prediction_error(model: RobotModel, unc: UncertaintyParams, rates: Rates,
                     shape: tuple[int, int], age: float) -> np.ndarray:
    """s age (|J_i q_dot_locked| + |J_i q_dot_cmd|) (n_c, n_e): a prediction by the commands moves
    the estimate at q_dot_cmd, the true robot at (1 - s) q_dot_cmd + s q_dot_locked, so over the
    age they part by s age |J_i (q_dot_locked - q_dot_cmd)| (|J_i q_dot_cmd| <= v + theta_dot
    |r_i| + l_i phi_dot_i)."""
    if unc.slip <= 0.0 or rates.locked is None:
        return np.zeros(shape)
    legs = np.array(rates.legs)
    leg_rate = np.where(model.circle_leg >= 0, legs[model.circle_leg_index], 0.0)
    lever = np.hypot(*model.circle_anchor.T) + model.circle_reach
    commanded = rates.v + rates.yaw * lever + model.circle_reach * leg_rate
    locked = np.max(np.linalg.norm(rates.locked, axis=-1), axis=0)
    return np.broadcast_to((unc.slip * age * (locked + commanded))[:, None], shape).copy()


def collision_margin(model: RobotModel, params: ControllerParams, unc: UncertaintyParams,
                     state: KinematicState, pose_covariance: np.ndarray | None, age: float,
                     rates: Rates, pairs: Pairs | None = None, predicted: bool = False) -> float:
    """m_c (m), added to every d of Eq. (14) (circles and walls)."""
    if not unc.enable:
        return 0.0
    return collision_terms(model, params, unc, state, pose_covariance, age, rates, pairs,
                           predicted).margin


def slip_margins(params: ControllerParams, unc: UncertaintyParams, rates: Rates,
                 normals: np.ndarray | None, circles: int) -> np.ndarray:
    """s w_ij / ((1 - s) eta_o), (n_c, n_e): w_ij the fastest push of the commands' locked
    velocities towards element j, max(0, -n_ij . J_i q_dot_locked) (without normals, n_e = 1 and
    w_i = |J_i q_dot_locked|). The true q_dot is (1 - s) q_dot_cmd + s q_dot_locked, so the gap
    of a pair closes at c_dot >= (1 - s) c_dot_cmd - s w >= -(1 - s) eta_o (c - m) - s w under its
    row c_dot_cmd >= -eta_o (c - m); with (1 - s) eta_o m >= s w that is c_dot >= -(1 - s) eta_o c,
    and c >= 0 holds (Gronwall)."""
    shape = (circles, 1 if normals is None else normals.shape[1])
    if unc.slip <= 0.0 or rates.locked is None:
        return np.zeros(shape)
    if normals is None:
        push = np.max(np.linalg.norm(rates.locked, axis=-1), axis=0)[:, None]
    else:
        push = np.maximum(np.max(-np.einsum("kic,ijc->kij", rates.locked, normals), axis=0), 0.0)
    if params.eta_collision <= 0.0:
        return np.where(push > 0.0, math.inf, 0.0)
    return unc.slip * push / ((1.0 - unc.slip) * params.eta_collision)


def balance_constants(model: RobotModel) -> tuple[float, float]:
    """(G, C): bounds on |grad_phi h_b| and on each |d^2 h_b / d phi_j^2| of the support line,
    h_b = d_b - sigma (p_com,y - p_w,y) with p_y = l cos(phi) for each mass and the wheel."""
    c = float(np.max(model.leg_moment)) / model.total_mass
    far = float(np.max(model.wheel_distance))
    return math.hypot(c + far, c), 2.0 * c + far


def balance_margin(model: RobotModel, params: ControllerParams, unc: UncertaintyParams,
                   rates: Rates) -> float:
    """m_b (m), added to d_b of Eq. (19). The legs end each cycle where they were commanded (a
    position from the measured angle), so only the period's motion bends away from the row.
    With rate limits on, the balance rows over the period (constraints/balance_period.py) bound
    that bend as well, so the C term is then conservative (0.45 mm at u_lim 0.8 rad/s), not
    needed; it is kept as the only bound with rate limits off and as what README's measured
    --ros-noise table ran with. The noise term has no row behind it."""
    if not unc.enable:
        return 0.0
    grad, curvature = balance_constants(model)
    gain = injected_gain(params.eta_balance * params.dt)
    leg_rate = max(rates.legs)
    return (unc.confidence * math.sqrt(gain) * grad * unc.sigma_legs
            + 0.5 * curvature * leg_rate ** 2 * params.dt ** 2)
