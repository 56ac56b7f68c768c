"""Batched whole-body thermal network, discretised exactly with a zero-order hold (paper eq. 3, 4).

Continuous model for the n capacitive nodes (motors, then passive nodes), the boundary node being an
input held at the ambient temperature:

    C_i dT_i/dt = -sum_j (T_i - T_j) / R_ij + Q_i          (j over neighbours, ambient included)

In state-space form dx/dt = F x + G u with x the n node temperatures [C] and the input
u = [Q_1..Q_n [W], T_ambient [C]] (length n + 1). Over one step h with u held constant,
x(k+1) = A x(k) + B u(k), A = expm(F h), B = int_0^h expm(F s) ds G (docs/THERMAL.md#discretisation:
the paper's eq. 4 writes x(k+1) on both sides, a typo). A and B are computed once in float64 with the
augmented-matrix exponential and stored on the device in the network's dtype.

Per-env parameters (:meth:`ThermalNetwork.set_env_parameters`, the thermal randomisation terms): factors on
each motor's Joule coefficient, driver power, heat capacity and resistance to ambient. Once an env has its
own, every env gets its own (A, B), discretised in one batched matrix exponential when the parameters
change (not in the step), and the step uses batched products; until then all envs share one (A, B).

Motor heat: Q = joule_coeff * tau_rms^2 + driver_power + friction_torque * |joint speed| [W]
(:mod:`.heat`: :func:`~.heat.motor_heat`, the part that depends on the motion, and
:func:`~.heat.constant_heat`); passive nodes get their constant power.
"""

from __future__ import annotations

import torch

from legged_thermal.masks import assign_rows, rows

from .cbf import CBFConfig, derive_gamma_T, zero_torque_rate_at_clip_max
from .heat import constant_heat, motor_heat
from .params import ThermalParams

ENV_PARAMETERS = ("joule_scale", "driver_power_scale", "capacitance_scale", "ambient_resistance_scale")
"""The per-env, per-motor factors of :meth:`ThermalNetwork.set_env_parameters` [-], on the parameter file's
Joule coefficient, driver power, motor heat capacity and motor-to-ambient resistance."""


def conductances(params: ThermalParams) -> tuple[torch.Tensor, torch.Tensor]:
    """The network's conductances, in float64 on the CPU.

    Args:
        params: The network.

    Returns:
        ``(L, g)``: the weighted Laplacian L (n, n) [W/K] of the capacitive nodes, the conductance to the
        boundary included on its diagonal, and each node's conductance to the boundary g (n,) [W/K].
    """
    n = params.num_states
    index = {name: i for i, name in enumerate(params.state_names)}
    conductance = torch.zeros(n, n, dtype=torch.float64)  # weighted Laplacian incl. boundary [W/K]
    to_boundary = torch.zeros(n, dtype=torch.float64)
    for edge in params.edges:
        g = 1.0 / edge.resistance
        a, b = index.get(edge.node_a), index.get(edge.node_b)
        for i, j in ((a, b), (b, a)):
            if i is None:
                continue
            conductance[i, i] += g
            if j is None:  # the other end is the boundary node
                to_boundary[i] += g
            else:
                conductance[i, j] -= g
    return conductance, to_boundary


def state_space_matrices(params: ThermalParams) -> tuple[torch.Tensor, torch.Tensor]:
    """Continuous-time matrices of the network, in float64 on the CPU.

    Args:
        params: The network.

    Returns:
        ``(F, G)``: F (n, n) [1/s] and G (n, n + 1), where the first n inputs are node heat [W] (so
        that column block is diag(1/C) [K/J]) and the last input is the ambient temperature [C]
        (that column is g_ambient / C [1/s]).
    """
    conductance, to_boundary = conductances(params)
    inv_c = 1.0 / torch.tensor(params.capacitances, dtype=torch.float64)
    F = -inv_c[:, None] * conductance
    G = torch.cat([torch.diag(inv_c), (inv_c * to_boundary)[:, None]], dim=1)
    return F, G


def discretize_zoh(F: torch.Tensor, G: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Exact zero-order-hold discretisation via the augmented matrix exponential, batched over leading
    dimensions.

    Args:
        F: State matrix (..., n, n) [1/s].
        G: Input matrix (..., n, m).
        dt: Step h [s].

    Returns:
        ``(A, B)``: A = expm(F h) (..., n, n) and B = int_0^h expm(F s) ds G (..., n, m), in F's dtype
        and on its device.
    """
    n, m = G.shape[-2:]
    augmented = F.new_zeros(*F.shape[:-2], n + m, n + m)
    augmented[..., :n, :n] = F * dt
    augmented[..., :n, n:] = G * dt
    exp = torch.linalg.matrix_exp(augmented)
    return exp[..., :n, :n].clone(), exp[..., :n, n:].clone()


def barrier_gamma_T(params: ThermalParams, barrier: CBFConfig, *, dt: float) -> float:
    """gamma_T of eq. 8 [1/min] for the network ``params`` stepped every ``dt`` [s], with ``barrier``'s
    reference state: the :attr:`ThermalNetwork.gamma_T` of such a network, without building one.

    Raises:
        ValueError: If a motor does not cool in the eq. 8 reference state.
    """
    F, G = state_space_matrices(params)
    A, B = discretize_zoh(F, G, float(dt))
    rate = zero_torque_rate_at_clip_max(A, B, float(dt), params.num_motors, constant_heat(params), barrier)
    return derive_gamma_T(rate, barrier)


def time_constants(params: ThermalParams) -> torch.Tensor:
    """Time constants of the network's modes, -1/eigenvalue of F, sorted ascending [s] (float64)."""
    F, _ = state_space_matrices(params)
    eigenvalues = torch.linalg.eigvals(F).real  # real: F is similar to a symmetric matrix
    return torch.sort(-1.0 / eigenvalues).values


def _affine(out: torch.Tensor, bias: torch.Tensor, x: torch.Tensor, matrix_T: torch.Tensor) -> None:
    """``out = bias + x @ matrix_T`` in place, rows (N, k): ``matrix_T`` (k, j) and ``bias`` (j,) shared by
    all envs, or (N, k, j) and (N, j) one per env."""
    if matrix_T.dim() == 3:
        torch.baddbmm(bias.unsqueeze(1), x.unsqueeze(1), matrix_T, out=out.unsqueeze(1))
    else:
        torch.addmm(bias, x, matrix_T, out=out)


def _add_product(out: torch.Tensor, x: torch.Tensor, matrix_T: torch.Tensor) -> None:
    """``out += x @ matrix_T`` in place (shapes as in :func:`_affine`)."""
    if matrix_T.dim() == 3:
        out.unsqueeze(1).baddbmm_(x.unsqueeze(1), matrix_T)
    else:
        out.addmm_(x, matrix_T)


def _add_scaled(out: torch.Tensor, value: torch.Tensor, vector: torch.Tensor) -> None:
    """``out += value * vector`` in place: ``value`` (N,), ``vector`` (j,) shared or (N, j) per env."""
    if vector.dim() == 2:
        out.addcmul_(value.unsqueeze(1), vector)
    else:
        out.addr_(value, vector)


class ThermalNetwork:
    """Temperatures of ``num_envs`` thermal networks, advanced one policy step at a time.

    Buffers are allocated once and updated in place (``step`` does no host sync and no allocation, but for
    the first step after :meth:`set_env_parameters`, which discretises the envs' networks), so the step
    can be captured in a CUDA graph. The tensors returned by ``step`` are these buffers: clone
    them to keep a value past the next step.

    Attributes:
        params: The network parameters.
        dt: Step h [s].
        motor_names: Motor node names (M,).
        node_names: All node names (n + 1,): motors, passive nodes, boundary.
        temperature: Node temperatures (N, n + 1) [C], the last column the ambient.
        ambient: Ambient temperature per env (N,) [C], a view of ``temperature[:, -1]``.
        dTdt: Motor temperature derivative after the last step or reset (N, M) [K/s].
        cbf: T_max, the barrier's clip band and the eq. 8 reference condition of ``gamma_T``.
        env_parameters: Each env's factors on the file's motor parameters by name (:data:`ENV_PARAMETERS`),
            (N, M) [-] float64; empty until :meth:`set_env_parameters` is first called.
    """

    def __init__(
        self,
        params: ThermalParams,
        num_envs: int,
        device: str | torch.device,
        dt: float = 0.02,
        *,
        cbf: CBFConfig = CBFConfig(),  # noqa: B008 (frozen, so a shared default is safe)
        dtype: torch.dtype = torch.float32,
    ) -> None:
        """Build the discrete model and the buffers; every env starts at 25 C with 25 C ambient.

        Args:
            params: Network parameters.
            num_envs: Number of envs N.
            device: Device of the buffers.
            dt: Step h [s] (the policy step).
            cbf: T_max, the clip band and the eq. 8 reference condition that give gamma_T (a task's
                ``env.thermal.barrier``).
            dtype: Dtype of the buffers and matrices (float32; float64 for tests).
        """
        self.params = params
        self.dt = float(dt)
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.dtype = dtype
        self.cbf = cbf
        self.motor_names: tuple[str, ...] = params.motor_names
        self.node_names: tuple[str, ...] = params.node_names
        m, n = params.num_motors, params.num_states
        self._num_motors, self._num_states = m, n

        F, G = state_space_matrices(params)
        A, B = discretize_zoh(F, G, self.dt)
        q_const = constant_heat(params)
        self._A64, self._B64 = A, B
        # gamma_T stays the nominal network's under per-env parameters: the barrier's reference is the
        # model, the same for every env, not what each env's motors happen to be.
        self._gamma_rate = zero_torque_rate_at_clip_max(A, B, self.dt, m, q_const, cbf)
        try:
            self._gamma_T: float | ValueError = derive_gamma_T(self._gamma_rate, cbf)
        except ValueError as error:  # a network that does not cool: only gamma_T is undefined
            self._gamma_T = error
        self._stale = False
        """Whether ``env_parameters`` changed since the per-env matrices were computed."""
        self._joule: float | torch.Tensor = params.joule_coeff
        self.env_parameters: dict[str, torch.Tensor] = {}
        self._set_step_matrices(F, G, A, B, q_const)

        self.temperature = torch.full((num_envs, n + 1), 25.0, device=self.device, dtype=dtype)
        self.ambient = self.temperature[:, n]
        self.dTdt = torch.zeros(num_envs, m, device=self.device, dtype=dtype)
        self._motor_heat = torch.zeros(num_envs, m, device=self.device, dtype=dtype)
        self._abs_speed = torch.zeros(num_envs, m, device=self.device, dtype=dtype)
        self._increment = torch.zeros(num_envs, n, device=self.device, dtype=dtype)
        self._sum = torch.zeros(num_envs, n, device=self.device, dtype=dtype)
        # Rounding error of the last state update (Kahan summation): the per-step increment is ~1e-5 of
        # the temperature, so plain float32 addition would drift by ~0.01 K over minutes.
        self._compensation = torch.zeros(num_envs, n, device=self.device, dtype=dtype)
        self._update_derivative()  # zero-torque derivative of the initial state

    def _set_step_matrices(
        self, F: torch.Tensor, G: torch.Tensor, A: torch.Tensor, B: torch.Tensor, q_const: torch.Tensor
    ) -> None:
        """The tensors of the step from F, G, A, B (float64, see :func:`discretize_zoh`) and the constant
        heat ``q_const`` (n,), shared by all envs, or the same with a leading dimension N, one per env."""
        m, n = self._num_motors, self._num_states
        steady = -torch.linalg.solve(F, G)  # x_ss = steady @ u

        def dev(t: torch.Tensor) -> torch.Tensor:
            return t.to(device=self.device, dtype=self.dtype).contiguous()

        def constant(matrix: torch.Tensor) -> torch.Tensor:
            """``matrix @ q_const``, shared (n,) or per env (N, n)."""
            return matrix @ q_const if q_const.dim() == 1 else (matrix @ q_const.unsqueeze(-1)).squeeze(-1)

        # x(k+1) = x + (A - I) x + B_m q + B_c + b_amb T_amb; (A - I) keeps float32 precision near I.
        self._A_minus_I_T = dev((A - torch.eye(n, dtype=A.dtype, device=A.device)).mT)
        self._B_motor_T = dev(B[..., :m].mT)
        self._B_const = dev(constant(B[..., :n]))
        self._B_ambient = dev(B[..., n])
        # dT/dt of the motors: F_m x + q / C_m + g_c + g_amb T_amb.
        self._F_motor_T = dev(F[..., :m, :].mT)
        self._inv_C_motor = dev(G[..., :m, :m].diagonal(dim1=-2, dim2=-1))
        self._G_const = dev(constant(G[..., :m, :n]))
        self._G_ambient = dev(G[..., :m, n])
        self._steady_motor_T = dev(steady[..., :m].mT)
        self._steady_const = dev(constant(steady[..., :n]))
        self._steady_ambient = dev(steady[..., n])

    def set_env_parameters(
        self,
        env_mask: torch.Tensor,
        *,
        joule_scale: torch.Tensor | None = None,
        driver_power_scale: torch.Tensor | None = None,
        capacitance_scale: torch.Tensor | None = None,
        ambient_resistance_scale: torch.Tensor | None = None,
    ) -> None:
        """Give the envs in ``env_mask`` their own motor parameters, as factors on the parameter file's.

        Each factor is (N, M) [-] (one per env and motor), or None to keep the current one; only the rows
        of the envs in the mask are read. From the first call on, every env has its own (A, B) (the envs
        not yet given factors: the file's parameters, factor 1): they are discretised for all envs in one
        batched matrix exponential at the next step, reset or steady state, so several calls cost one.
        ``gamma_T`` and :meth:`matrices` stay the file's network's.

        Args:
            env_mask: The envs to change (N,), bool.
            joule_scale: Factor on the Joule coefficient k.
            driver_power_scale: Factor on the constant driver heat.
            capacitance_scale: Factor on the motor's heat capacity.
            ambient_resistance_scale: Factor on the resistance of the motor's edge to the ambient.
        """
        if not self.env_parameters:
            ones = torch.ones(self.num_envs, self._num_motors, device=self.device, dtype=torch.float64)
            self.env_parameters = {name: ones.clone() for name in ENV_PARAMETERS}
        given = (joule_scale, driver_power_scale, capacitance_scale, ambient_resistance_scale)
        for name, factor in zip(ENV_PARAMETERS, given, strict=True):
            if factor is not None:
                assign_rows(self.env_parameters[name], env_mask.to(self.device), factor.to(torch.float64))
        self._stale = True

    def _refresh(self) -> None:
        """Discretise every env's network from ``env_parameters`` if they changed (batched, float64)."""
        if not self._stale:
            return
        m, num_envs = self._num_motors, self.num_envs
        factor = self.env_parameters
        conductance, to_boundary = (t.to(self.device) for t in conductances(self.params))
        capacitance = torch.tensor(self.params.capacitances, dtype=torch.float64, device=self.device)
        capacitance = capacitance.repeat(num_envs, 1)
        capacitance[:, :m] *= factor["capacitance_scale"]
        env_to_boundary = to_boundary.repeat(num_envs, 1)
        env_to_boundary[:, :m] /= factor["ambient_resistance_scale"]
        laplacian = conductance - torch.diag(to_boundary) + torch.diag_embed(env_to_boundary)
        inv_c = 1.0 / capacitance
        F = -inv_c.unsqueeze(-1) * laplacian
        G = torch.cat([torch.diag_embed(inv_c), (inv_c * env_to_boundary).unsqueeze(-1)], dim=-1)
        q_const = constant_heat(self.params).to(self.device).repeat(num_envs, 1)
        q_const[:, :m] *= factor["driver_power_scale"]
        A, B = discretize_zoh(F, G, self.dt)
        self._set_step_matrices(F, G, A, B, q_const)
        self._joule = (self.params.joule_coeff * factor["joule_scale"]).to(self.dtype).contiguous()
        self._stale = False

    # ----------------------------------------------------------------------------------------------

    @property
    def motor_temperature(self) -> torch.Tensor:
        """Motor temperatures (N, M) [C], a view of ``temperature``."""
        return self.temperature[:, : self._num_motors]

    @property
    def gamma_T(self) -> float:
        """Barrier rate from eq. 8 with this network's A(h) and B(h) [1/min] (see :class:`CBFConfig`).

        Raises:
            ValueError: If a motor does not cool in the eq. 8 reference state.
        """
        if isinstance(self._gamma_T, ValueError):
            raise self._gamma_T
        return self._gamma_T

    @property
    def cbf_reference_rate(self) -> torch.Tensor:
        """dT0/dt per motor in the eq. 8 reference state (M,) [K/min], float64 on the CPU."""
        return self._gamma_rate.clone()

    def matrices(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The discrete ``(A, B)`` of this network's step, float64 on the CPU (see :func:`discretize_zoh`)."""
        return self._A64.clone(), self._B64.clone()

    # ----------------------------------------------------------------------------------------------

    def reset(
        self,
        env_mask: torch.Tensor,
        motor_temperature: torch.Tensor,
        ambient: torch.Tensor,
        pc_temperature: torch.Tensor | None = None,
    ) -> None:
        """Set the temperatures of the envs in ``env_mask``; the others keep theirs (no host sync).

        The passive nodes (the PC) default to the mean initial motor temperature of the env: the robot
        is assumed to have been on long enough for the trunk to share the motors' temperature. ``dTdt``
        of the reset envs becomes the derivative at zero torque and zero joint speed.

        Args:
            env_mask: The envs to reset (N,), bool.
            motor_temperature: Initial motor temperatures (N, M), or (N,) for all motors alike [C].
            ambient: Ambient temperature (N,) [C].
            pc_temperature: Initial passive-node temperatures (N,) or (N, P) [C]; None: see above.

        Of the values, only the rows of the reset envs are read.
        """
        m, n = self._num_motors, self._num_states
        num_envs = self.num_envs
        motor = motor_temperature.to(self.temperature)
        if motor.dim() == 1:
            motor = motor[:, None].expand(num_envs, m)
        if pc_temperature is None:
            passive = motor.mean(dim=1, keepdim=True).expand(num_envs, n - m)
        else:
            passive = pc_temperature.to(self.temperature)
            passive = passive[:, None].expand(num_envs, n - m) if passive.dim() == 1 else passive
        values = torch.cat([motor, passive, ambient.to(self.temperature)[:, None]], dim=1)
        mask = env_mask.to(self.device)
        assign_rows(self.temperature, mask, values)
        self._compensation.masked_fill_(rows(mask, self._compensation), 0.0)
        self._refresh()
        derivative = torch.empty_like(self.dTdt)
        _affine(derivative, self._G_const, values[:, :n], self._F_motor_T)
        _add_scaled(derivative, values[:, n], self._G_ambient)
        assign_rows(self.dTdt, mask, derivative)

    def step(self, tau_rms: torch.Tensor, joint_speed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance all envs by one step h with the input held constant over it.

        Args:
            tau_rms: RMS motor torque over the step (N, M) [N m] (paper eq. 6).
            joint_speed: Joint speed (N, M) [rad/s], for the friction heat.

        Returns:
            ``(motor_temperature, dTdt)``: motor temperatures (N, M) [C] after the step, and the
            continuous derivative (N, M) [K/s] at the new state with this step's input. Both are the
            network's buffers (overwritten by the next step).
        """
        self._refresh()
        q = self._motor_heat  # motion-dependent motor heat [W]; the driver heat is in the constants
        torch.mul(tau_rms, tau_rms, out=q)
        motor_heat(
            q,
            joint_speed,
            joule_coeff=self._joule,
            friction_torque=self.params.friction_torque,
            out=q,
            abs_speed=self._abs_speed,
        )

        x = self.temperature[:, : self._num_states]
        increment = self._increment
        _affine(increment, self._B_const, x, self._A_minus_I_T)
        _add_product(increment, q, self._B_motor_T)
        _add_scaled(increment, self.ambient, self._B_ambient)
        increment.sub_(self._compensation)
        torch.add(x, increment, out=self._sum)
        torch.sub(self._sum, x, out=self._compensation)
        self._compensation.sub_(increment)
        x.copy_(self._sum)
        self._update_derivative(q)
        return self.motor_temperature, self.dTdt

    def _update_derivative(self, motor_heat: torch.Tensor | None = None) -> None:
        x = self.temperature[:, : self._num_states]
        _affine(self.dTdt, self._G_const, x, self._F_motor_T)
        if motor_heat is not None:
            self.dTdt.addcmul_(motor_heat, self._inv_C_motor)
        _add_scaled(self.dTdt, self.ambient, self._G_ambient)

    # ----------------------------------------------------------------------------------------------

    def overheat(self, threshold_C: float | None = None) -> torch.Tensor:
        """Motors at or above ``threshold_C`` [C] (N, M), bool; None: at or above ``cbf.t_max``."""
        return self.motor_temperature >= (self.cbf.t_max if threshold_C is None else threshold_C)

    def steady_state(
        self,
        tau_rms: torch.Tensor,
        joint_speed: torch.Tensor,
        ambient: torch.Tensor | float,
    ) -> torch.Tensor:
        """Temperatures reached under a constant input (not a buffer; allocates).

        Args:
            tau_rms: RMS motor torque (..., M) [N m]; (N, M) once the envs have their own parameters.
            joint_speed: Joint speed (..., M) [rad/s], shaped as ``tau_rms``.
            ambient: Ambient temperature (...,) or a number [C].

        Returns:
            Node temperatures (..., n + 1) [C], the last entry the ambient.
        """
        self._refresh()
        tau = torch.as_tensor(tau_rms, device=self.device, dtype=self.dtype)
        speed = torch.as_tensor(joint_speed, device=self.device, dtype=self.dtype)
        heat = motor_heat(
            tau.square(), speed, joule_coeff=self._joule, friction_torque=self.params.friction_torque
        )
        amb = torch.as_tensor(ambient, device=self.device, dtype=self.dtype)
        amb = amb.expand(heat.shape[:-1])
        if self._steady_motor_T.dim() == 3:  # one matrix per env
            motor_part = (heat.unsqueeze(-2) @ self._steady_motor_T).squeeze(-2)
        else:
            motor_part = heat @ self._steady_motor_T
        x = motor_part + self._steady_const + amb[..., None] * self._steady_ambient
        return torch.cat([x, amb[..., None]], dim=-1)


__all__ = [
    "ENV_PARAMETERS",
    "ThermalNetwork",
    "barrier_gamma_T",
    "conductances",
    "discretize_zoh",
    "state_space_matrices",
    "time_constants",
]
