"""flexmotion's assumed-modes model against the Exudyn model of the same robot.

Three comparisons:

- :func:`compare_frequencies`: natural frequencies at rest, motors locked or free, at several
  poses — Exudyn's ANCF model against ``Robot3RRR(params, modes=n)`` for several n;
- :func:`compare_response`: the time response to one link-side torque history (e.g. the rigid
  inverse-dynamics torques of the paper's quintic move, :func:`quintic_torque`) — platform
  pose and root strains of both models, and the residual vibration after the move;
- :func:`compare_servo_response`: the response to one motor-angle history followed exactly
  (an ideal servo; the quintic's rigid inverse kinematics), for model variants
  (n modes, with or without foreshortening) — the root strains during the move and the
  residual vibration with the motors held at the goal.

The flexmotion side uses :class:`flexmotion.robots.Robot3RRR` and its own integration of
q̈ = −M⁻¹·r (torque drive) or :func:`flexmotion.sim.simulate` with an
:class:`~flexmotion.sim.IdealServo` (angle drive); the Exudyn side is
:mod:`flexmotion.validate.exudyn_model`, which shares nothing with it but the parameters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from flexmotion.errors import ConfigError, ModelError
from flexmotion.validate.exudyn_model import (
    DEFAULT_ELEMENTS,
    ExudynResponse,
    ExudynRobot,
    RobotSpec,
)

__all__ = [
    "FrequencyComparison",
    "ModelResponse",
    "ResponseComparison",
    "compare_frequencies",
    "compare_response",
    "compare_servo_response",
    "quintic_torque",
    "reference_move",
    "simulate_flexmotion",
]

RIGID_MODES = 3  # free motors: the platform's three rigid-body modes come first
SIM_RTOL, SIM_ATOL = 1e-9, 1e-10  # flexmotion side, far below the model differences shown
# flexmotion's samples per compared sample: its cubic spline onto Exudyn's times then errs by
# ~(ω·Δt)⁴/384 ≈ 1e-6 relative at 470 Hz, the highest mode compared.
SERVO_OVERSAMPLING = 4


PAPER_DISTANCE = 0.030  # m, the paper's move along x (docs/model.md §6)


def reference_move(params, *, distance: float = PAPER_DISTANCE) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal poses of the paper's move (docs/model.md §6), shape (3,) each.

    x: R/2 → R/2 + distance at y = R/(2√3), φ = 0 (187.5 → 217.5 mm for the reference robot
    and the paper's 30 mm).
    """
    start = np.array([params.base_side / 2, params.base_side / (2 * np.sqrt(3)), 0.0])
    return start, start + np.array([distance, 0.0, 0.0])


@dataclass(frozen=True)
class FrequencyComparison:
    """Natural frequencies of both models at several poses.

    Attributes
    ----------
    poses : ndarray, shape (n_poses, 3)
    motors : {"locked", "free"}
    exudyn : ndarray, shape (n_poses, count)
        Exudyn's lowest elastic frequencies (Hz); with free motors the three rigid-body
        modes are dropped.
    flexmotion : dict[int, ndarray]
        Per number of modes n, shape (n_poses, min(count, 3·n)) (Hz), same ordering.
    elements : int
        ANCF elements per link on the Exudyn side.
    """

    poses: np.ndarray
    motors: str
    exudyn: np.ndarray
    flexmotion: dict[int, np.ndarray]
    elements: int

    def relative_error(self, modes: int) -> np.ndarray:
        """(f_flexmotion − f_exudyn)/f_exudyn for ``modes`` per link, shape (n_poses, k)."""
        ours = self.flexmotion[modes]
        return ours / self.exudyn[:, : ours.shape[1]] - 1


def compare_frequencies(
    params,
    poses: Sequence[Sequence[float]],
    *,
    modes: Sequence[int] = (1, 2, 3),
    motors: Literal["locked", "free"] = "locked",
    elements: int = DEFAULT_ELEMENTS,
    count: int = 6,
) -> FrequencyComparison:
    """Natural frequencies of Exudyn's model and of flexmotion's with several mode counts.

    Parameters
    ----------
    params : flexmotion.robots.RobotParameters
    poses : sequence of (x, y, φ)
        Platform poses (m, m, rad), each at rest with straight links.
    modes : sequence of int
        Numbers of assumed modes per link for flexmotion.
    motors : {"locked", "free"}
        docs/model.md §6 definitions; Exudyn's hubs are locked by constraints or left free.
    elements : int
        ANCF cable elements per link.
    count : int
        Number of elastic frequencies compared.

    Returns
    -------
    FrequencyComparison
    """
    from flexmotion.robots import Robot3RRR

    if motors not in ("locked", "free"):
        raise ConfigError(f"motors must be 'locked' or 'free', got {motors!r}")
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if poses.shape[1] != 3:
        raise ConfigError(f"poses must have shape (n_poses, 3), got {poses.shape}")
    skip = RIGID_MODES if motors == "free" else 0
    spec = RobotSpec.from_parameters(params)
    exudyn = np.array(
        [
            ExudynRobot(spec, pose, elements=elements, motors=motors).natural_frequencies()[
                skip : skip + count
            ]
            for pose in poses
        ]
    )
    ours = {}
    for n in modes:
        robot = Robot3RRR(params, modes=n)
        ours[n] = np.array(
            [
                robot.natural_frequencies(robot.coordinates(pose), motors=motors)[
                    skip : skip + count
                ]
                for pose in poses
            ]
        )
    return FrequencyComparison(
        poses=poses, motors=motors, exudyn=exudyn, flexmotion=ours, elements=elements
    )


def quintic_torque(params, *, duration: float) -> Callable[[float], np.ndarray]:
    """Rigid inverse-dynamics torques of the paper's quintic move (eq. (27), docs/model.md §7).

    Parameters
    ----------
    params : flexmotion.robots.RobotParameters
    duration : float
        Move time t_d (s); the paper's is 0.0508 s.

    Returns
    -------
    torque : callable
        t → link-side torque (3,) (N·m), zero outside [0, t_d].
    """
    from flexmotion.planning.baselines import Quintic, StraightLine
    from flexmotion.robots import Robot3RRR
    from flexmotion.sim import Trajectory

    start, goal = reference_move(params)
    path = StraightLine(start, goal, Quintic(duration))
    return Trajectory.from_path(Robot3RRR(params, rigid=True), path).torque


@dataclass(frozen=True)
class ModelResponse:
    """Platform pose and root strains of one model on the comparison's time grid.

    Attributes
    ----------
    pose : ndarray, shape (3, n_t)
        (x, y, φ) (m, m, rad).
    root_strain : ndarray, shape (3, n_t)
        ε_i at the link roots, positive when the link bends counter-clockwise.
    """

    pose: np.ndarray
    root_strain: np.ndarray

    @classmethod
    def of(cls, robot, q: np.ndarray) -> ModelResponse:
        """The response of a flexmotion model from its coordinates q (nq, n_t)."""
        strain = np.asarray(robot.root_strain.map(q.shape[1])(q))
        return cls(pose=robot.pose_of(q), root_strain=strain)


@dataclass(frozen=True)
class ResponseComparison:
    """Time responses of Exudyn's model and of flexmotion's to one torque history.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    move_end : float
        End of the commanded move (s); after it the torque is zero and the robot vibrates
        freely (residual vibration).
    goal : ndarray, shape (3,)
        Rigid goal pose, the reference of the residual pose error.
    exudyn : ModelResponse
    flexmotion : dict[int or tuple[int, bool], ModelResponse]
        Per flexmotion model: the number of modes n (:func:`compare_response`) or
        (n, foreshortening) (:func:`compare_servo_response`); the methods take this key.
    exudyn_axial_force : ndarray, shape (3, n_t), optional
        Exudyn's section normal force near each link root (N, tension positive).
    """

    t: np.ndarray
    move_end: float
    goal: np.ndarray
    exudyn: ModelResponse
    flexmotion: dict[int, ModelResponse]
    exudyn_axial_force: np.ndarray | None = None

    @property
    def residual(self) -> np.ndarray:
        """Boolean mask of the samples after the move, shape (n_t,)."""
        return self.t > self.move_end

    def strain_difference(
        self, modes: int, *, window: Literal["all", "move", "residual"] = "all"
    ):
        """Peak and RMS over time and links of ε_flexmotion − ε_exudyn.

        Returns
        -------
        peak, rms : float
            Absolute differences; divide by :meth:`peak_strain` for a relative measure.
        """
        mask = self._window(window)
        diff = self.flexmotion[modes].root_strain[:, mask] - self.exudyn.root_strain[:, mask]
        return float(np.max(np.abs(diff))), float(np.sqrt(np.mean(diff**2)))

    def pose_difference(self, modes: int, *, window: Literal["all", "residual"] = "all"):
        """Peak and RMS over time of η_flexmotion − η_exudyn per pose component.

        Returns
        -------
        peak, rms : ndarray, shape (3,)
            (m, m, rad).
        """
        mask = self._window(window)
        diff = self.flexmotion[modes].pose[:, mask] - self.exudyn.pose[:, mask]
        return np.max(np.abs(diff), axis=1), np.sqrt(np.mean(diff**2, axis=1))

    def peak_strain(self, model: int | Literal["exudyn"] = "exudyn", *, window="all") -> float:
        """Peak |ε| over links and time of one model (``"exudyn"`` or a mode count)."""
        response = self.exudyn if model == "exudyn" else self.flexmotion[model]
        return float(np.max(np.abs(response.root_strain[:, self._window(window)])))

    def link_peak_error(self, modes, link: int, *, window="all") -> float:
        """Relative error of the peak |ε| of one link (0-based), flexmotion against Exudyn."""
        mask = self._window(window)
        ours = np.max(np.abs(self.flexmotion[modes].root_strain[link, mask]))
        reference = np.max(np.abs(self.exudyn.root_strain[link, mask]))
        return float(ours / reference - 1)

    def residual_pose_amplitude(self, model: int | Literal["exudyn"] = "exudyn") -> np.ndarray:
        """Peak |η − η_goal| after the move, per component, shape (3,) (m, m, rad)."""
        response = self.exudyn if model == "exudyn" else self.flexmotion[model]
        residual = response.pose[:, self.residual] - self.goal[:, None]
        return np.max(np.abs(residual), axis=1)

    def _window(self, window: str) -> np.ndarray:
        if window == "all":
            return np.ones_like(self.t, dtype=bool)
        if window == "residual":
            return self.residual
        if window == "move":
            return ~self.residual
        raise ConfigError(f"window must be 'all', 'move' or 'residual', got {window!r}")


def simulate_flexmotion(
    robot, torque: Callable[[float], np.ndarray], start: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Integrate flexmotion's model from rest with straight links at ``start``.

    q̈ = −M(q)⁻¹·r(q, q̇, 0, τ) from the robot's own ``mass_matrix`` and inverse-dynamics
    ``residual`` (docs/model.md §4), by ``solve_ivp`` (DOP853, SIM_RTOL/SIM_ATOL). This bypasses
    ``robot.forward_dynamics``, whose CasADi linear solve was measured noisy at the 1e-5
    relative level for modes ≥ 2 (so that adaptive integrators stall on it).

    Parameters
    ----------
    robot : flexmotion.robots.Robot3RRR
    torque : callable
        t → link-side torque (3,) (N·m).
    start : ndarray, shape (3,)
        Start pose.
    t : ndarray, shape (n_t,)
        Output times, from 0.

    Returns
    -------
    q : ndarray, shape (nq, n_t)
    """
    from scipy.integrate import solve_ivp

    nq = robot.nq
    zero = np.zeros(nq)

    def rhs(time: float, z: np.ndarray) -> np.ndarray:
        q, qd = z[:nq], z[nq:]
        tau = np.asarray(torque(time), dtype=float).reshape(3)
        residual = np.asarray(robot.residual(q, qd, zero, tau)).ravel()
        return np.concatenate([qd, -np.linalg.solve(np.asarray(robot.mass_matrix(q)), residual)])

    q0 = robot.coordinates(start)
    solution = solve_ivp(
        rhs, (0.0, float(t[-1])), np.concatenate([q0, zero]), method="DOP853", t_eval=t,
        rtol=SIM_RTOL, atol=SIM_ATOL,
    )  # fmt: skip
    if not solution.success:
        raise ModelError(f"flexmotion's model could not be integrated: {solution.message}")
    return solution.y[:nq]


def compare_response(
    params,
    torque: Callable[[float], np.ndarray],
    *,
    move_end: float,
    t_end: float,
    modes: Sequence[int] = (1, 2, 3),
    elements: int = DEFAULT_ELEMENTS,
    step: float = 1e-5,
    output_step: float = 2e-4,
) -> ResponseComparison:
    """Simulate both models from rest at the start pose under the same torque history.

    Parameters
    ----------
    params : flexmotion.robots.RobotParameters
    torque : callable
        t → link-side torque (3,) (N·m), zero after ``move_end``.
    move_end : float
        End of the move (s).
    t_end : float
        End of the simulation (s), > move_end to see the residual vibration.
    modes : sequence of int
        Mode counts of the flexmotion models simulated.
    elements : int
        ANCF elements per link.
    step : float
        Exudyn's fixed step (s).
    output_step : float
        Spacing of the compared samples (s).

    Returns
    -------
    ResponseComparison
    """
    from flexmotion.robots import Robot3RRR

    if not 0 < move_end < t_end:
        raise ConfigError(f"need 0 < move_end < t_end, got move_end={move_end}, t_end={t_end}")
    start, goal = reference_move(params)
    spec = RobotSpec.from_parameters(params)
    exudyn: ExudynResponse = ExudynRobot(
        spec, start, elements=elements, motors="torque", torque=torque
    ).simulate(t_end, step=step, output_step=output_step)
    t = exudyn.t
    ours = {}
    for n in modes:
        robot = Robot3RRR(params, modes=n)
        ours[n] = ModelResponse.of(robot, simulate_flexmotion(robot, torque, start, t))
    return ResponseComparison(
        t=t,
        move_end=move_end,
        goal=goal,
        exudyn=ModelResponse(pose=exudyn.pose, root_strain=exudyn.root_strain),
        flexmotion=ours,
    )


def compare_servo_response(
    params,
    *,
    duration: float,
    distance: float = PAPER_DISTANCE,
    t_after: float,
    variants: Sequence[tuple[int, bool]] = ((1, False), (1, True)),
    elements: int = DEFAULT_ELEMENTS,
    step: float = 1e-5,
    output_step: float = 2e-4,
) -> ResponseComparison:
    """Both models driven by the same motor angles: the quintic's, followed exactly.

    The motor angles are the rigid inverse kinematics of the quintic straight-line move
    (docs/model.md §7, eq. (27)) of ``distance`` along x in ``duration``, held at the goal after
    it. Exudyn prescribes them on its hubs by coordinate constraints; flexmotion follows them
    with :class:`flexmotion.sim.IdealServo`. Under an angle drive the load on the links
    scales with the distance, so a quarter of the distance is a quarter of the load.

    Parameters
    ----------
    params : flexmotion.robots.RobotParameters
    duration : float
        Move time t_d (s).
    distance : float
        Length of the move along x (m); the paper's is 30 mm.
    t_after : float
        Time simulated after the move (s), motors held: the residual vibration.
    variants : sequence of (int, bool)
        flexmotion models as (modes per link, foreshortening).
    elements, step, output_step
        As in :func:`compare_response`.

    Returns
    -------
    ResponseComparison
        Keyed by the variants.
    """
    from scipy.interpolate import CubicSpline

    from flexmotion.planning.baselines import Quintic, StraightLine
    from flexmotion.robots import Robot3RRR
    from flexmotion.sim import IdealServo, Trajectory, simulate

    if not (np.isfinite(duration) and duration > 0 and np.isfinite(t_after) and t_after > 0):
        raise ConfigError(
            f"need duration > 0 and t_after > 0 (s), got duration={duration}, t_after={t_after}"
        )
    start, goal = reference_move(params, distance=distance)
    trajectory = Trajectory.from_path(
        Robot3RRR(params, rigid=True), StraightLine(start, goal, Quintic(duration))
    )
    spec = RobotSpec.from_parameters(params)
    exudyn: ExudynResponse = ExudynRobot(
        spec, start, elements=elements, motors="angle",
        angle=lambda time: trajectory.command(time)[0],
    ).simulate(duration + t_after, step=step, output_step=output_step)  # fmt: skip
    t = exudyn.t
    ours = {}
    for modes, foreshortening in variants:
        robot = Robot3RRR(params, modes=modes, foreshortening=foreshortening)
        result = simulate(
            robot, trajectory, servo=IdealServo(), t_after=t_after, rtol=SIM_RTOL,
            atol=SIM_ATOL, sample_rate=SERVO_OVERSAMPLING / output_step,
        )  # fmt: skip
        q = CubicSpline(result.t, result.q, axis=1)(t)
        ours[(modes, foreshortening)] = ModelResponse.of(robot, q)
    return ResponseComparison(
        t=t,
        move_end=duration,
        goal=goal,
        exudyn=ModelResponse(pose=exudyn.pose, root_strain=exudyn.root_strain),
        flexmotion=ours,
        exudyn_axial_force=exudyn.axial_force,
    )
