"""The flexible 3RRR robot as CasADi functions shared by the planner and the simulator.

Model: docs/model.md §1–§4 (which fixes and overrides Kong, Chen & Ji, "Optimal point-to-point
motion planning of flexible parallel manipulator with multi-interval Radau pseudospectral
method"). Generalized coordinates q = (x, y, φ, m), with the flexible coordinates stored
mode-major, q[3 + 3·(k − 1) + (i − 1)] = m_i^k (link i, mode k), so q[3:6] are always the
first-mode (n = 1: root-curvature) coordinates of links 1, 2, 3.

Every body has a constant mass matrix M_b in velocities v_b = J_b(q)·q̇ that are time
derivatives of positions P_b(q) (platform pose; per chain the beam coordinates (θ_i, m_i),
which also carry the rotor; the elbow point A_i and rod end B_i), so the equations of motion
are the inverse-dynamics residual

    r(q, q̇, q̈, τ) = Σ_b J_bᵀ·M_b·(J_b·q̈ + J̇_b·q̇) + K·q + D·q̇ − J_θᵀ·τ = 0.

The positions are simple trigonometric functions of the *extended* coordinates z = (q, θ);
θ(q) is defined implicitly by the three closures g_i(θ_i, η, m_i) = |B_i − A_i|² − l2² = 0.
With ``jacobians="implicit"`` (the default) the expensive closed form θ(q) (atan2, arccos)
is evaluated but never differentiated: J_θ = −diag(∂g/∂θ)⁻¹·∂g/∂q and
θ̈ = J_θ·q̈ − diag(∂g/∂θ)⁻¹·(żᵀ·∇²g·ż), the second derivative of the closure along ż. With
``jacobians="direct"`` CasADi differentiates θ(q) itself; the two are the same equations and
serve as a cross-check (and the "before" of the benchmark).
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np
from scipy.linalg import block_diag

from flexmotion.errors import ConfigError
from flexmotion.robots.kinematics import (
    Geometry,
    closure_residual,
    elbow_points,
    platform_vertices,
    theta_closed_form,
)
from flexmotion.robots.modes import BeamModes
from flexmotion.robots.parameters import RobotParameters
from flexmotion.robots.poses import PoseHelpers

__all__ = ["Robot3RRR"]

JACOBIAN_METHODS = ("implicit", "direct")
RPM_PER_RAD_S = 60.0 / (2.0 * np.pi)


def spd_solve(a: ca.SX, b: ca.SX) -> ca.SX:
    """Solve a·x = b for a symmetric positive definite ``a`` by a symbolic Cholesky factorization.

    ``ca.solve`` on SX factorizes without pivoting in an order that is not stable for SPD
    matrices: with M(q) conditioned at 1e8–1e10 (n ≥ 2 modes per link, where the flexible
    coordinates carry masses ~1e-4 beside 10 kg for the platform) it lost 4e-7 (n = 2) to 1e-4
    (n = 3) relative accuracy. Cholesky needs no pivoting for SPD matrices and is backward stable
    (Golub & Van Loan, *Matrix Computations*, 4th ed., §4.2), so the explicit q̈ keeps the
    accuracy of a numeric solve while staying an SX expression that can be differentiated and
    mapped.

    Parameters
    ----------
    a : casadi.SX, shape (n, n)
        Symmetric positive definite (only the lower triangle is read).
    b : casadi.SX, shape (n, k)

    Returns
    -------
    casadi.SX, shape (n, k)
    """
    n = a.shape[0]
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        pivot = a[j, j] - sum((low[j][k] ** 2 for k in range(j)), ca.SX(0))
        low[j][j] = ca.sqrt(pivot)
        for i in range(j + 1, n):
            dot = sum((low[i][k] * low[j][k] for k in range(j)), ca.SX(0))
            low[i][j] = (a[i, j] - dot) / low[j][j]
    y = [None] * n
    for i in range(n):  # forward substitution: L·y = b
        y[i] = (b[i, :] - sum((low[i][k] * y[k] for k in range(i)), ca.SX.zeros(1, b.shape[1])))
        y[i] = y[i] / low[i][i]
    x = [None] * n
    for i in reversed(range(n)):  # back substitution: Lᵀ·x = y
        rest = sum((low[k][i] * x[k] for k in range(i + 1, n)), ca.SX.zeros(1, b.shape[1]))
        x[i] = (y[i] - rest) / low[i][i]
    return ca.vertcat(*x)


class Robot3RRR(PoseHelpers):
    """The flexible (or rigid) 3RRR planar parallel robot of docs/model.md.

    Parameters
    ----------
    params : RobotParameters
        Physical parameters (SI).
    modes : int, default 1
        Assumed curvature modes per active link, n ≥ 1 (docs/model.md §2); n = 1 is the reference.
    rigid : bool, default False
        Rigid links: no flexible coordinates, q = η = (x, y, φ); ``modes`` is ignored.
    curvature_points : int or None
        Samples per link of the curvature (``curvature_samples``), at ξ = s/n_s,
        s = 0 … n_s − 1 (the tip carries no moment). Default: 1 (the root) when n = 1,
        else 4·n.
    jacobians : {"implicit", "direct"}, default "implicit"
        How J_θ and J̇_θ·q̇ are formed (see the module docstring).
    foreshortening : bool, default False
        Include the foreshortening of the inextensible active links (docs/model.md §9): the
        elbow moves back along the link by u_i = ½·m_iᵀ·S·m_i, S = l1³·∫ψ_j′ψ_k′
        (:meth:`BeamModes.shortening_matrix`), in every position built on A_i — closures,
        θ(q), J_θ, the elbow and rod velocities, energy, Δη. Second order in m: the
        linearization at rest, hence the natural frequencies, is unchanged.

    Attributes
    ----------
    nq : int
        Number of generalized coordinates, 3 + 3·n (3 when rigid).
    stiffness_matrix, damping_matrix : ndarray, shape (nq, nq)
        K and D.
    theta, theta_jacobian, mass_matrix, residual, forward_dynamics, motor_speed_rpm,
    elastic_displacement, root_strain, curvature_samples, energy : casadi.Function
        SX functions, callable on SX, MX and DM and mappable (``.map(N)``):
        ``theta(q) -> (3,)``, ``theta_jacobian(q) -> (3, nq)``, ``mass_matrix(q) -> (nq, nq)``,
        ``residual(q, qd, qdd, tau) -> (nq,)``, ``forward_dynamics(q, qd, tau) -> (nq,)``,
        ``motor_speed_rpm(q, qd) -> (3,)``, ``elastic_displacement(q) -> (3,)``,
        ``root_strain(q) -> (3,)``, ``curvature_samples(q) -> (3·n_s,)`` (link-major),
        ``energy(q, qd) -> scalar``.
    coriolis, generalized_force, root_stress : casadi.Function
        Extensions: ``coriolis(q, qd) -> (nq,)`` c(q, q̇) (so that
        r = M·q̈ + c + K·q + D·q̇ − J_θᵀ·τ), ``generalized_force(q, tau) -> (nq,)`` J_θᵀ·τ,
        ``root_stress(q) -> (3,)`` σ_i = E·ε_i (Pa).
    ik_cos_argument, closure : casadi.Function
        Helpers of the numeric kinematics: ``ik_cos_argument(q) -> (3,)`` the arccos
        arguments of the closed-form θ (a chain cannot close where |·| > 1);
        ``closure(q, theta) -> (g (3,), ∂g/∂η (3, 3), ∂g_i/∂θ_i (3,))``.
    """

    def __init__(
        self,
        params: RobotParameters,
        *,
        modes: int = 1,
        rigid: bool = False,
        curvature_points: int | None = None,
        jacobians: Literal["implicit", "direct"] = "implicit",
        foreshortening: bool = False,
    ) -> None:
        if not isinstance(params, RobotParameters):
            raise ConfigError(f"params must be a RobotParameters, got {type(params).__name__}")
        if jacobians not in JACOBIAN_METHODS:
            raise ConfigError(f"jacobians must be one of {JACOBIAN_METHODS}, got {jacobians!r}")
        if not isinstance(rigid, bool):
            raise ConfigError(f"rigid must be a bool, got {rigid!r}")
        if not isinstance(foreshortening, bool):
            raise ConfigError(f"foreshortening must be a bool, got {foreshortening!r}")
        self.params = params
        self.rigid = rigid
        self.jacobians = jacobians
        self.foreshortening = foreshortening and not rigid
        self.shapes = None if rigid else BeamModes(modes)
        self.modes = 0 if rigid else int(modes)
        self.nq = 3 + 3 * self.modes
        self.geometry = Geometry.from_parameters(params)
        if curvature_points is None:
            curvature_points = 1 if self.modes <= 1 else 4 * self.modes
        if isinstance(curvature_points, bool) or not (
            isinstance(curvature_points, int) and curvature_points >= 1
        ):
            raise ConfigError(f"curvature_points must be an integer ≥ 1, got {curvature_points!r}")
        self.curvature_points = curvature_points
        self.curvature_xi = np.arange(curvature_points) / curvature_points
        self.stiffness_matrix, self.damping_matrix = self._elastic_matrices()
        self._build()

    # ------------------------------------------------------------------ model pieces
    def _flexible(self, q: ca.SX) -> list[ca.SX]:
        """Per link i the (n,) flexible coordinates m_i (mode-major storage)."""
        return [ca.vertcat(*[q[3 + 3 * k + i] for k in range(self.modes)]) for i in range(3)]

    def _tip_deflections(self, q: ca.SX) -> ca.SX:
        """δ_i = l1²·Σ_k ψ_k(1)·m_i^k, shape (3,)."""
        if self.rigid:
            return ca.SX.zeros(3)
        tip = self.geometry.l1**2 * self.shapes.tip
        return ca.vertcat(*[ca.dot(ca.DM(tip), mi) for mi in self._flexible(q)])

    def _shortenings(self, q: ca.SX) -> ca.SX | None:
        """u_i = ½·m_iᵀ·S·m_i, shape (3,), or None when the model leaves it out."""
        if not self.foreshortening:
            return None
        s = ca.DM(self.shapes.shortening_matrix(self.geometry.l1))
        return ca.vertcat(*[0.5 * ca.bilin(s, mi, mi) for mi in self._flexible(q)])

    def _elastic_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        k = np.zeros((self.nq, self.nq))
        d = np.zeros((self.nq, self.nq))
        if self.rigid:
            return k, d
        p, n = self.params, self.modes
        k_link = self.shapes.beam_stiffness_matrix(p.bending_stiffness, p.active_length)
        d_link = self.shapes.beam_damping_matrix(
            p.damping_ratio, p.linear_density, p.bending_stiffness, p.active_length
        )
        for i in range(3):
            idx = [3 + 3 * j + i for j in range(n)]
            k[np.ix_(idx, idx)] = k_link
            d[np.ix_(idx, idx)] = d_link
        return k, d

    def _positions(self, q: ca.SX, theta: ca.SX) -> tuple[ca.SX, np.ndarray]:
        """Body positions P(q, θ) and their constant mass matrix M_P (docs/model.md §4).

        Returns
        -------
        positions : SX, shape (n_P,)
            (x, y, φ), then per chain (θ_i, m_i^1 … m_i^n, A_i, B_i).
        mass : ndarray, shape (n_P, n_P)
            Block diagonal: diag(m_p, m_p, I_p); per chain the beam matrix in (θ̇, ṁ) plus
            the reflected rotor inertia on θ̇, and the elbow + passive-rod matrix in (v_A, v_B).
        """
        p = self.params
        if self.rigid:
            beam = np.array([[p.linear_density * p.active_length**3 / 3.0]])
        else:
            beam = self.shapes.beam_mass_matrix(p.linear_density, p.active_length)
        beam = beam.copy()
        beam[0, 0] += p.reflected_rotor_inertia
        # Passive rod (m_b/6)(|v_A|² + v_A·v_B + |v_B|²) plus the elbow mass at A.
        rod = np.array(
            [
                [p.rod_mass / 3.0 + p.elbow_mass, p.rod_mass / 6.0],
                [p.rod_mass / 6.0, p.rod_mass / 3.0],
            ]
        )
        rod = np.kron(rod, np.eye(2))
        platform = np.diag([p.platform_mass, p.platform_mass, p.platform_inertia])

        eta = q[:3]
        delta = self._tip_deflections(q)
        elbows = elbow_points(self.geometry, theta, delta, self._shortenings(q))
        vertices = platform_vertices(self.geometry, eta)
        flexible = [ca.SX(0, 1)] * 3 if self.rigid else self._flexible(q)
        parts, blocks = [eta], [platform]
        for i in range(3):
            parts += [theta[i], flexible[i], elbows[i], vertices[i]]
            blocks += [beam, rod]
        return ca.vertcat(*parts), block_diag(*blocks)

    # ------------------------------------------------------------------ build
    def _build(self) -> None:
        nq = self.nq
        q = ca.SX.sym("q", nq)
        qd = ca.SX.sym("qd", nq)
        qdd = ca.SX.sym("qdd", nq)
        tau = ca.SX.sym("tau", 3)
        theta_q, cos_argument = theta_closed_form(
            self.geometry, q[:3], self._tip_deflections(q), self._shortenings(q)
        )

        kinematics = (
            self._implicit_kinematics if self.jacobians == "implicit" else self._direct_kinematics
        )
        # J_θ (3, nq); J_P (n_P, nq) with body velocities J_P·q̇; Σ_b J_bᵀ·M_b·a_b (nq,).
        jac_theta, pos_jac, inertial = kinematics(q, qd, qdd, theta_q)
        _, mass_p = self._positions(q, theta_q)
        k, d = ca.DM(self.stiffness_matrix), ca.DM(self.damping_matrix)
        residual = inertial + ca.mtimes(k, q) + ca.mtimes(d, qd) - ca.mtimes(jac_theta.T, tau)
        mass = ca.mtimes([pos_jac.T, ca.DM(mass_p), pos_jac])
        mass = ca.tril2symm(ca.tril(mass))  # exactly symmetric, whatever the rounding
        velocity = ca.mtimes(pos_jac, qd)
        energy = 0.5 * ca.bilin(ca.DM(mass_p), velocity, velocity) + 0.5 * ca.bilin(k, q, q)

        bias = ca.substitute(residual, qdd, ca.DM.zeros(nq))
        qdd_explicit = spd_solve(mass, -bias)
        coriolis = ca.substitute(inertial, qdd, ca.DM.zeros(nq))  # c(q, q̇) = J_Pᵀ M_P J̇_P q̇
        generalized_force = ca.mtimes(jac_theta.T, tau)

        eta_jac, m_jac = jac_theta[:, :3], jac_theta[:, 3:]
        if self.rigid:
            displacement = ca.SX.zeros(3)
            root = ca.SX.zeros(3)
            samples = ca.SX.zeros(3 * self.curvature_points)
        else:
            displacement = -ca.solve(eta_jac, ca.mtimes(m_jac, q[3:]))
            half_depth = self.params.thickness / 2.0
            root_row = ca.DM(self.shapes.root).T
            sample_mat = ca.DM(self.shapes.curvature_matrix(self.curvature_xi))
            flexible = self._flexible(q)
            root = half_depth * ca.vertcat(*[ca.mtimes(root_row, mi) for mi in flexible])
            samples = ca.vertcat(*[ca.mtimes(sample_mat, mi) for mi in flexible])

        rpm = ca.mtimes(jac_theta, qd) * self.params.gear_ratio * RPM_PER_RAD_S
        opts = {"cse": True}

        def fn(name, inputs, names, output, out_name):
            return ca.Function(name, inputs, [output], names, [out_name], opts)

        self.theta = fn("theta", [q], ["q"], theta_q, "theta")
        self.ik_cos_argument = fn("ik_cos_argument", [q], ["q"], cos_argument, "cos_argument")
        self.theta_jacobian = fn("theta_jacobian", [q], ["q"], jac_theta, "J_theta")
        self.mass_matrix = fn("mass_matrix", [q], ["q"], mass, "M")
        self.residual = ca.Function(
            "residual", [q, qd, qdd, tau], [residual], ["q", "qd", "qdd", "tau"], ["r"], opts
        )
        self.forward_dynamics = ca.Function(
            "forward_dynamics", [q, qd, tau], [qdd_explicit], ["q", "qd", "tau"], ["qdd"], opts
        )
        self.motor_speed_rpm = ca.Function(
            "motor_speed_rpm", [q, qd], [rpm], ["q", "qd"], ["rpm"], opts
        )
        self.elastic_displacement = fn(
            "elastic_displacement", [q], ["q"], displacement, "delta_eta"
        )
        self.root_strain = fn("root_strain", [q], ["q"], root, "strain")
        self.root_stress = fn(
            "root_stress", [q], ["q"], self.params.youngs_modulus * root, "stress"
        )
        self.coriolis = ca.Function("coriolis", [q, qd], [coriolis], ["q", "qd"], ["c"], opts)
        self.generalized_force = ca.Function(
            "generalized_force", [q, tau], [generalized_force], ["q", "tau"], ["Q"], opts
        )
        self.curvature_samples = fn("curvature_samples", [q], ["q"], samples, "kappa")
        self.energy = ca.Function("energy", [q, qd], [energy], ["q", "qd"], ["E"], opts)

        # Closure in (η, θ, m) for the numeric forward kinematics.
        theta_sym = ca.SX.sym("theta", 3)
        closure = closure_residual(
            self.geometry, q[:3], theta_sym, self._tip_deflections(q), self._shortenings(q)
        )
        self.closure = ca.Function(
            "closure",
            [q, theta_sym],
            [closure, ca.jacobian(closure, q[:3]), ca.diag(ca.jacobian(closure, theta_sym))],
            ["q", "theta"],
            ["g", "dg_deta", "dg_dtheta"],
            opts,
        )

    def _implicit_kinematics(self, q, qd, qdd, theta_q):
        """J_θ, J_P and the inertial forces Σ J_bᵀ·M_b·a_b without differentiating θ(q).

        In the extended coordinates z = (q, θ) the positions P(z) and closures g(z) are
        simple trigonometric expressions. The closures give θ̇ = J_θ·q̇ and
        θ̈ = J_θ·q̈ − (żᵀ·∇²g·ż)/(∂g/∂θ), and the inertial forces are formed in z,
        R_z = P_zᵀ·M_P·(P_z·z̈ + żᵀ·∇²P·ż), then reduced: R_q + J_θᵀ·R_θ (virtual work,
        δθ = J_θ·δq). Forming R in z first keeps the very sparse P_z instead of the dense
        J_P = P_q + P_θ·J_θ, which makes the residual and its derivatives ~20 % smaller.
        """
        nq = self.nq
        z = ca.SX.sym("z", nq + 3)
        vz = ca.SX.sym("vz", nq + 3)
        az = ca.SX.sym("az", nq + 3)
        zq, zt = z[:nq], z[nq:]
        positions, mass_p = self._positions(zq, zt)
        closure = closure_residual(
            self.geometry, zq[:3], zt, self._tip_deflections(zq), self._shortenings(zq)
        )
        g_z = ca.jacobian(closure, z)
        g_theta = ca.diag(g_z[:, nq:])
        jac_theta_z = -g_z[:, :nq] / ca.repmat(g_theta, 1, nq)
        theta_bias_z = -ca.jtimes(ca.jtimes(closure, z, vz), z, vz) / g_theta
        p_z = ca.jacobian(positions, z)
        acc_p = ca.mtimes(p_z, az) + ca.jtimes(ca.jtimes(positions, z, vz), z, vz)
        forces_z = ca.mtimes(p_z.T, ca.mtimes(ca.DM(mass_p), acc_p))
        pos_jac_z = p_z[:, :nq] + ca.mtimes(p_z[:, nq:], jac_theta_z)
        jac_fn = ca.Function("theta_jacobian_ext", [z], [jac_theta_z, pos_jac_z])
        bias_fn = ca.Function("theta_bias_ext", [z, vz], [theta_bias_z])
        force_fn = ca.Function("inertial_forces_ext", [z, vz, az], [forces_z])

        z_q = ca.vertcat(q, theta_q)
        jac_theta, pos_jac = jac_fn(z_q)
        vz_q = ca.vertcat(qd, ca.mtimes(jac_theta, qd))
        az_q = ca.vertcat(qdd, ca.mtimes(jac_theta, qdd) + bias_fn(z_q, vz_q))
        forces = force_fn(z_q, vz_q, az_q)
        inertial = forces[:nq] + ca.mtimes(jac_theta.T, forces[nq:])
        return jac_theta, pos_jac, inertial

    def _direct_kinematics(self, q, qd, qdd, theta_q):
        """J_θ, J_P and Σ J_bᵀ·M_b·(J_b·q̈ + J̇_b·q̇) by differentiating θ(q) directly."""
        positions, mass_p = self._positions(q, theta_q)
        jac_theta = ca.jacobian(theta_q, q)
        pos_jac = ca.jacobian(positions, q)
        acc = ca.mtimes(pos_jac, qdd) + ca.jtimes(ca.mtimes(pos_jac, qd), q, qd)
        inertial = ca.mtimes(pos_jac.T, ca.mtimes(ca.DM(mass_p), acc))
        return jac_theta, pos_jac, inertial

    # ------------------------------------------------------------------ conveniences
    def coordinates(self, eta, m=None) -> np.ndarray:
        """Assemble q (nq,) from a pose η (3,) and flexible coordinates m (3·n,), default 0."""
        eta = np.asarray(eta, dtype=float).reshape(3)
        if m is None:
            m = np.zeros(self.nq - 3)
        m = np.asarray(m, dtype=float).reshape(-1)
        if m.size != self.nq - 3:
            raise ConfigError(f"m must have {self.nq - 3} entries (3·modes), got {m.size}")
        return np.concatenate([eta, m])

    def pose_of(self, q):
        """The pose rows (x, y, φ) of q (nq, …): the inverse of :meth:`coordinates`'s η."""
        return q[:3]

    def flex_of(self, q):
        """The flexible rows m of q (nq, …), mode-major (3 × modes rows)."""
        return q[3:]

    def natural_frequencies(
        self, q0, *, motors: Literal["locked", "free"] = "locked"
    ) -> np.ndarray:
        """Natural frequencies (Hz) linearized at rest at q0; see flexmotion.robots.linear."""
        from flexmotion.robots.linear import natural_frequencies

        return natural_frequencies(self, q0, motors=motors)

    def __repr__(self) -> str:
        kind = "rigid" if self.rigid else f"modes={self.modes}"
        if self.foreshortening:
            kind += ", foreshortening=True"
        return f"Robot3RRR({kind}, nq={self.nq}, jacobians={self.jacobians!r})"
