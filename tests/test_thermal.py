"""Tests of the thermal network: parameters, exact discretisation, CBF gamma_T, identification, CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

from legged_thermal.eval.calibrate import write_calibration
from legged_thermal.thermal.cbf import CBFConfig, cbf_barrier, derive_gamma_T
from legged_thermal.thermal.heat import constant_heat, motor_heat
from legged_thermal.thermal.network import (
    ENV_PARAMETERS,
    ThermalNetwork,
    barrier_gamma_T,
    discretize_zoh,
    state_space_matrices,
    time_constants,
)
from legged_thermal.thermal.params import (
    ThermalParams,
    ThermalParamsError,
    default_params_path,
    load_thermal_params,
)
from legged_thermal.thermal.sysid import fit_thermal_params, parameter_groups, scaled_params

F64 = torch.float64


@pytest.fixture(scope="module")
def a1() -> ThermalParams:
    return load_thermal_params()


def one_node(resistance: float = 2.0, capacitance: float = 400.0, **heat: float) -> ThermalParams:
    return ThermalParams.from_graph(
        ["m"],
        {"m": capacitance},
        {"m -- ambient": resistance},
        joule_coeff=heat.pop("joule_coeff", 0.4),
        **heat,
    )


def every(n: int) -> torch.Tensor:
    """The (n,) bool mask selecting all n envs."""
    return torch.ones(n, dtype=torch.bool)


# --------------------------------------------------------------------------------------------------
# parameters


def test_packaged_a1_file(a1: ThermalParams) -> None:
    assert a1.node_names[-2:] == ("PC", "ambient") and len(a1.node_names) == 14
    assert a1.motor_names[:3] == ("FR_hip", "FR_thigh", "FR_calf") and a1.motor_names[-1] == "RL_calf"
    assert len(a1.edges) == 27
    assert a1.resistance_of("FL_calf -- FL_thigh") == 1.5
    assert a1.resistance_of("PC -- ambient") == 1.5
    assert a1.capacitance_of("PC") == 1500.0
    assert a1.constant_power == (12.0,)
    assert (a1.driver_power, a1.friction_torque) == (1.0, 0.2)
    raw = tomllib.loads(default_params_path().read_text())
    assert raw["heat"]["joule_coeff"] == 0.4  # the estimate stays in [heat]
    if raw["calibration"]["status"] == "calibrated":  # and the calibrated value replaces it
        assert a1.joule_coeff == raw["calibration"]["joule_coeff"] and "calibrated" in a1.note
    else:
        assert a1.joule_coeff == 0.4
    assert "estimate" in a1.note


def test_joule_coeff_override_and_calibration(a1: ThermalParams, tmp_path: Path) -> None:
    assert a1.replace(joule_coeff=0.33).joule_coeff == 0.33
    with pytest.raises(ThermalParamsError, match="joule_coeff"):
        a1.replace(joule_coeff=-1.0)
    path = tmp_path / "calibrated.toml"
    path.write_text(default_params_path().read_text())
    write_calibration(path, 0.31, "a test")
    params = load_thermal_params(path)
    assert params.joule_coeff == 0.31 and "calibrated" in params.note


@pytest.mark.parametrize(
    ("resistances", "capacitances", "message"),
    [
        ({"m -- ambient": -1.0}, {"m": 400.0}, "'m -- ambient' must be > 0"),
        ({"m -- ambient": 2.0}, {"m": 0.0}, "capacitance of node 'm'"),
        ({"m -- ambient": 2.0, "m -- pc": 1.0}, {"m": 400.0}, "unknown node 'pc'"),
        ({"m -- ambient": 2.0, "m - x": 1.0}, {"m": 400.0}, "malformed edge name 'm - x'"),
        ({"m -- ambient": 2.0, "ambient -- m": 1.0}, {"m": 400.0}, "'ambient -- m' is given twice"),
        (
            {"m -- ambient": 2.0, "m -- q": 1.0},
            {"m": 400.0, "q": 10.0, "island": 5.0},
            "'island' not connected",
        ),
    ],
)
def test_validation_names_the_offender(resistances: dict, capacitances: dict, message: str) -> None:
    passive = [name for name in capacitances if name != "m"]
    with pytest.raises(ThermalParamsError, match=message):
        ThermalParams.from_graph(["m"], capacitances, resistances, joule_coeff=0.4, passive=passive)


def test_file_errors_name_the_key(tmp_path: Path) -> None:
    base = default_params_path().read_text()
    cases = {
        base.replace('"RL_hip -- PC" = 8.0', '"RL_hip -- PCX" = 8.0'): "unknown node 'PCX'",
        base.replace(
            "joule_coeff = 0.4 ", "joule_coef = 0.4 "
        ): "heat.joule_coef .*did you mean 'joule_coeff'",
        base.replace('"PC -- ambient" = 1.5', '"PC -- ambient" = 1.5\n"ambient -- PC" = 2.0'): "twice",
    }
    for i, (text, message) in enumerate(cases.items()):
        path = tmp_path / f"case{i}.toml"
        path.write_text(text)
        with pytest.raises(ThermalParamsError, match=message):
            load_thermal_params(path)


# --------------------------------------------------------------------------------------------------
# the discrete model


def test_one_node_matches_exponential() -> None:
    params = one_node(resistance=2.0, capacitance=400.0, driver_power=1.0, friction_torque=0.2)
    net = ThermalNetwork(params, 1, "cpu", dt=0.02, dtype=F64)
    net.reset(every(1), torch.tensor([35.0]), torch.tensor([25.0]))
    tau, speed = torch.tensor([[10.0]], dtype=F64), torch.tensor([[3.0]], dtype=F64)
    heat = 0.4 * 10.0**2 + 1.0 + 0.2 * 3.0
    t_inf, rc = 25.0 + 2.0 * heat, 800.0
    for k in range(1, 5001):
        temperature, dTdt = net.step(tau, speed)
        if k % 500 == 0:
            t = k * 0.02
            expected = t_inf + (35.0 - t_inf) * math.exp(-t / rc)
            assert abs(float(temperature[0, 0]) - expected) < 1e-6
            assert abs(float(dTdt[0, 0]) - (t_inf - expected) / rc) < 1e-9


def test_two_nodes_exchange_conserves_energy() -> None:
    # Both nodes hang on the boundary through 1e12 K/W: over 100 s the boundary carries ~1e-9 J, so the
    # total heat C T changes only by the input. The continuous form is checked exactly as well.
    params = ThermalParams.from_graph(
        ["a", "b"],
        {"a": 400.0, "b": 250.0},
        {"a -- b": 1.5, "a -- ambient": 1e12, "b -- ambient": 1e12},
        joule_coeff=0.5,
    )
    F, _ = state_space_matrices(params)
    capacitance = torch.tensor(params.capacitances, dtype=F64)
    assert torch.allclose(capacitance @ F, -torch.full((2,), 1e-12, dtype=F64), atol=1e-15)
    net = ThermalNetwork(params, 1, "cpu", dt=0.02, dtype=F64)
    net.reset(every(1), torch.tensor([[60.0, 30.0]]), torch.tensor([25.0]))
    energy0 = float(net.temperature[0, :2] @ capacitance)
    tau = torch.tensor([[2.0, 0.0]], dtype=F64)
    for _ in range(5000):
        net.step(tau, torch.zeros_like(tau))
    energy = float(net.temperature[0, :2] @ capacitance)
    assert energy == pytest.approx(energy0 + 0.5 * 4.0 * 100.0, abs=1e-6)
    assert abs(float(net.temperature[0, 0] - net.temperature[0, 1])) < 30.0  # they did exchange heat


def _rk4(F: torch.Tensor, G: torch.Tensor, x: torch.Tensor, u: torch.Tensor, h: float, substeps: int):
    f = lambda x: F @ x + G @ u  # noqa: E731
    dt = h / substeps
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_zoh_step_equals_fine_rk4(a1: ThermalParams) -> None:
    generator = torch.Generator().manual_seed(0)
    F, G = state_space_matrices(a1)
    net = ThermalNetwork(a1, 1, "cpu", dt=0.5, dtype=F64)  # a long step makes the check meaningful
    x0 = 30.0 + 20.0 * torch.rand(13, generator=generator, dtype=F64)
    net.reset(every(1), x0[None, :12], torch.tensor([22.0]), pc_temperature=x0[12:13])
    x = x0.clone()
    for _ in range(20):
        tau = 12.0 * torch.rand(1, 12, generator=generator, dtype=F64)
        speed = 10.0 * torch.rand(1, 12, generator=generator, dtype=F64) - 5.0
        heat = constant_heat(a1).clone()
        heat[:12] += a1.joule_coeff * tau[0] ** 2 + 0.2 * speed[0].abs()
        u = torch.cat([heat, torch.tensor([22.0], dtype=F64)])
        x = _rk4(F, G, x, u, 0.5, 50)
        _, dTdt = net.step(tau, speed)
        assert torch.allclose(net.temperature[0, :13], x, atol=1e-9)
        assert torch.allclose(dTdt[0], (F @ x + G @ u)[:12], atol=1e-12)


def test_discretize_zoh_formula(a1: ThermalParams) -> None:
    F, G = state_space_matrices(a1)
    A, B = discretize_zoh(F, G, 0.02)
    assert torch.allclose(A, torch.linalg.matrix_exp(F * 0.02), atol=1e-14)
    assert torch.allclose(B, torch.linalg.solve(F, (A - torch.eye(13, dtype=F64)) @ G), atol=1e-12)


def test_steady_state_is_linear_solution(a1: ThermalParams) -> None:
    net = ThermalNetwork(a1, 2, "cpu", dt=50.0, dtype=F64)
    tau = torch.tensor([[3.0, 6.0, 10.0] * 4, [1.0, 2.0, 3.0] * 4], dtype=F64)
    speed = torch.full_like(tau, 2.0)
    ambient = torch.tensor([25.0, 10.0], dtype=F64)
    steady = net.steady_state(tau, speed, ambient)
    F, G = state_space_matrices(a1)
    for env in range(2):
        heat = constant_heat(a1).clone()
        heat[:12] += a1.joule_coeff * tau[env] ** 2 + 0.2 * speed[env]
        u = torch.cat([heat, ambient[env : env + 1]])
        assert torch.allclose(steady[env, :13], torch.linalg.solve(F, -G @ u), atol=1e-10)
        assert steady[env, 13] == ambient[env]
    net.reset(every(2), torch.full((2,), 40.0), ambient)
    for _ in range(800):  # 40000 s >> the slowest time constant (1500 s)
        net.step(tau, speed)
    assert torch.allclose(net.temperature, steady, atol=1e-6)
    assert torch.allclose(net.dTdt, torch.zeros_like(net.dTdt), atol=1e-9)


def test_batched_envs_are_independent(a1: ThermalParams) -> None:
    generator = torch.Generator().manual_seed(1)
    tau = 10.0 * torch.rand(3, 12, generator=generator)
    speed = 5.0 * torch.rand(3, 12, generator=generator)
    motors = 30.0 + 10.0 * torch.rand(3, 12, generator=generator)
    ambient = torch.tensor([5.0, 25.0, 40.0])
    batched = ThermalNetwork(a1, 3, "cpu")
    batched.reset(every(3), motors, ambient)
    for _ in range(200):
        batched.step(tau, speed)
    for env in range(3):
        single = ThermalNetwork(a1, 1, "cpu")
        single.reset(every(1), motors[env : env + 1], ambient[env : env + 1])
        for _ in range(200):
            single.step(tau[env : env + 1], speed[env : env + 1])
        assert torch.allclose(single.temperature[0], batched.temperature[env], atol=1e-5)
        assert torch.allclose(single.dTdt[0], batched.dTdt[env], atol=1e-7)
    # resetting one env leaves the others alone
    before = batched.temperature.clone()
    nan = float("nan")  # the rows of the envs kept are not read
    one = torch.tensor([False, True, False])
    batched.reset(one, torch.tensor([nan, 50.0, nan]), torch.tensor([nan, 20.0, nan]))
    assert torch.equal(batched.temperature[[0, 2]], before[[0, 2]])
    assert torch.allclose(batched.temperature[1], torch.tensor([50.0] * 13 + [20.0]))


def test_float32_tracks_float64_over_seven_minutes(a1: ThermalParams) -> None:
    nets = [ThermalNetwork(a1, 1, "cpu", dtype=dtype) for dtype in (torch.float32, F64)]
    tau = torch.tensor([[3.0, 6.0, 10.0] * 4])
    for net in nets:
        net.reset(every(1), torch.tensor([35.0]), torch.tensor([25.0]))
        for _ in range(21000):
            net.step(tau.to(net.dtype), torch.zeros_like(tau, dtype=net.dtype))
    assert torch.allclose(nets[0].temperature.double(), nets[1].temperature, atol=1e-4)
    assert nets[1].overheat(55.0).sum() == 4 and not nets[1].overheat(70.0).any()


def test_reset_shapes_and_defaults(a1: ThermalParams) -> None:
    net = ThermalNetwork(a1, 4, "cpu")
    motors = torch.arange(48, dtype=torch.float32).reshape(4, 12) + 30.0
    odd = torch.tensor([False, True, False, True])
    net.reset(odd, motors, torch.tensor([0.0, 21.0, 0.0, 20.0]))
    assert torch.allclose(net.motor_temperature[[3, 1]], motors[[3, 1]])
    assert torch.allclose(net.motor_temperature[[0, 2]], torch.full((2, 12), 25.0))  # not reset
    assert torch.allclose(net.temperature[[3, 1], 12], motors[[3, 1]].mean(dim=1))  # PC default: mean motor
    assert torch.allclose(net.ambient[[3, 1]], torch.tensor([20.0, 21.0]))
    first = torch.tensor([True, False, False, False])
    net.reset(first, torch.full((4,), 40.0), torch.full((4,), 25.0), pc_temperature=torch.full((4,), 33.0))
    assert float(net.temperature[0, 12]) == 33.0
    assert net.motor_temperature.shape == (4, 12) and net.dTdt.shape == (4, 12)
    assert (net.dTdt[0] < 0).all()  # zero-torque derivative of a 40 C robot in 25 C air
    out_before = net.dTdt.data_ptr(), net.temperature.data_ptr()
    net.step(torch.zeros(4, 12), torch.zeros(4, 12))
    assert (net.dTdt.data_ptr(), net.temperature.data_ptr()) == out_before  # buffers updated in place


# --------------------------------------------------------------------------------------------------
# per-env parameters


def test_per_env_parameters_match_the_rc_closed_form() -> None:
    """One node, three envs with their own R, C and heat: each follows T_amb + (T0 - T_amb) e^(-t/RC)
    + P R (1 - e^(-t/RC)) with its own values, exactly (the batched ZOH is exact at any step)."""
    k, driver, friction, r0, c0 = 0.4, 1.0, 0.2, 2.0, 400.0
    params = one_node(r0, c0, joule_coeff=k, driver_power=driver, friction_torque=friction)
    net = ThermalNetwork(params, 3, "cpu", dt=0.5, dtype=F64)
    joule, drive = torch.tensor([1.0, 1.5, 0.6], dtype=F64), torch.tensor([1.0, 2.0, 0.5], dtype=F64)
    cap, res = torch.tensor([1.0, 0.75, 1.25], dtype=F64), torch.tensor([1.0, 1.25, 0.8], dtype=F64)
    net.set_env_parameters(
        every(3),
        joule_scale=joule[:, None],
        driver_power_scale=drive[:, None],
        capacitance_scale=cap[:, None],
        ambient_resistance_scale=res[:, None],
    )
    t0, ambient = torch.tensor([35.0, 50.0, 20.0], dtype=F64), torch.tensor([25.0, 10.0, 40.0], dtype=F64)
    net.reset(every(3), t0, ambient)
    tau, speed = torch.tensor([[10.0], [6.0], [12.0]], dtype=F64), torch.full((3, 1), 3.0, dtype=F64)
    power = k * joule * tau[:, 0] ** 2 + driver * drive + friction * 3.0
    R, C = r0 * res, c0 * cap
    t_inf = ambient + power * R
    for step in range(1, 401):
        temperature, dTdt = net.step(tau, speed)
        if step % 100 == 0:
            decay = torch.exp(-step * 0.5 / (R * C))
            expected = ambient + (t0 - ambient) * decay + power * R * (1.0 - decay)
            assert torch.allclose(temperature[:, 0], expected, atol=1e-9, rtol=0.0)
            assert torch.allclose(dTdt[:, 0], (t_inf - expected) / (R * C), atol=1e-12, rtol=0.0)
    steady = net.steady_state(tau, speed, ambient)
    assert torch.allclose(steady[:, 0], t_inf, atol=1e-9, rtol=0.0)


def test_per_env_path_with_the_nominal_parameters_equals_the_shared_one(a1: ThermalParams) -> None:
    """Factors of 1 give every env the file's network: the batched path reproduces the shared one (float64
    to rounding, float32 to its own rounding over 2000 steps), and gamma_T stays the file's network's."""
    generator = torch.Generator().manual_seed(3)
    motors = 35.0 + 10.0 * torch.rand(3, 12, generator=generator)
    ambient = torch.tensor([10.0, 25.0, 35.0])
    inputs = [
        (10.0 * torch.rand(3, 12, generator=generator), torch.rand(3, 12, generator=generator))
        for _ in range(2000)
    ]
    for dtype, atol in ((F64, 1e-9), (torch.float32, 1e-4)):
        shared, per_env = (ThermalNetwork(a1, 3, "cpu", dtype=dtype) for _ in range(2))
        per_env.set_env_parameters(every(3), joule_scale=torch.ones(3, 12))
        for net in (shared, per_env):
            net.reset(every(3), motors, ambient)
            for tau, speed in inputs:
                net.step(tau.to(dtype), speed.to(dtype))
        assert per_env._A_minus_I_T.shape == (3, 13, 13) and shared._A_minus_I_T.shape == (13, 13)
        assert torch.allclose(per_env.temperature, shared.temperature, atol=atol, rtol=0.0)
        assert torch.allclose(per_env.dTdt, shared.dTdt, atol=atol * 1e-2, rtol=0.0)
        assert per_env.gamma_T == shared.gamma_T


def test_env_parameters_change_only_the_masked_envs(a1: ThermalParams) -> None:
    """Joule factor 1.5 for envs 0 and 2: their motors heat faster, env 1 follows the file's network, and
    only the factor given changes; ``gamma_T`` and ``matrices`` stay the file's."""
    mask = torch.tensor([True, False, True])
    net, nominal = ThermalNetwork(a1, 3, "cpu", dtype=F64), ThermalNetwork(a1, 3, "cpu", dtype=F64)
    gamma, (A, B) = net.gamma_T, net.matrices()
    net.set_env_parameters(mask, joule_scale=torch.full((3, 12), 1.5))
    assert net.env_parameters["joule_scale"][:, 0].tolist() == [1.5, 1.0, 1.5]
    assert all(torch.all(net.env_parameters[name] == 1.0) for name in ENV_PARAMETERS if name != "joule_scale")
    tau = torch.full((3, 12), 8.0, dtype=F64)
    for n in (net, nominal):
        n.reset(every(3), torch.full((3,), 35.0), torch.full((3,), 25.0))
        for _ in range(500):
            n.step(tau, torch.zeros_like(tau))
    assert torch.allclose(net.temperature[1], nominal.temperature[1], atol=1e-9)
    # Over the first 10 s a motor's temperature rises by about the extra heat over its capacity.
    extra = 0.5 * a1.joule_coeff * 8.0**2 * 10.0 / 400.0
    rise = net.motor_temperature[mask] - nominal.motor_temperature[mask]
    assert torch.allclose(rise, torch.full_like(rise, extra), rtol=0.02)
    assert net.gamma_T == gamma and all(
        torch.equal(x, y) for x, y in zip(net.matrices(), (A, B), strict=True)
    )


# --------------------------------------------------------------------------------------------------
# CBF


def test_gamma_T_satisfies_eq8_and_is_the_largest(a1: ThermalParams) -> None:
    cbf = CBFConfig()
    net = ThermalNetwork(a1, 1, "cpu", cbf=cbf)
    gamma = net.gamma_T
    assert 0.3 < gamma < 0.45
    A, B = net.matrices()
    x_clip = torch.full((13,), cbf.t_clip_max, dtype=F64)
    u0 = torch.cat([constant_heat(a1), torch.tensor([cbf.reference_ambient], dtype=F64)])
    rate = ((A @ x_clip + B @ u0 - x_clip) / 0.02 * 60.0)[:12]  # dT0/dt [K/min]
    assert torch.allclose(rate, net.cbf_reference_rate)
    barrier = lambda g: -rate + g * (cbf.t_max - cbf.t_clip_max)  # noqa: E731
    assert (barrier(gamma) >= -1e-12).all()
    assert (barrier(gamma * (1 + 1e-6)) < 0).any()
    # the pure barrier function agrees (motor at 65 C with the reference derivative)
    values = cbf_barrier(torch.full((12,), 65.0, dtype=F64), rate / 60.0, gamma, cbf)
    assert torch.allclose(values, barrier(gamma)) and float(values.min()) == pytest.approx(0.0, abs=1e-12)
    # without the constant heat the motors cool faster, so gamma_T is larger
    no_heat = ThermalNetwork(a1, 1, "cpu", cbf=CBFConfig(include_constant_heat=False))
    assert no_heat.gamma_T > gamma
    with pytest.raises(ValueError, match="does not cool"):
        derive_gamma_T(torch.tensor([1.0, -1.0]), cbf)


def test_gamma_T_without_a_network_is_the_network_s(a1: ThermalParams) -> None:
    for cbf, dt in ((CBFConfig(), 0.02), (CBFConfig(t_max=58.0, include_constant_heat=False), 0.1)):
        assert barrier_gamma_T(a1, cbf, dt=dt) == ThermalNetwork(a1, 1, "cpu", dt, cbf=cbf).gamma_T


def test_motor_heat_is_joule_and_friction_heat() -> None:
    """Q = k tau_rms^2 + f |joint speed| [W], per motor; written in place where asked."""
    tau_sq = torch.tensor([[4.0, 9.0]], dtype=F64)
    speed = torch.tensor([[-2.0, 3.0]], dtype=F64)
    joule = torch.tensor([[0.5, 0.25]], dtype=F64)
    heat = motor_heat(tau_sq, speed, joule_coeff=joule, friction_torque=0.1)
    assert torch.allclose(heat, torch.tensor([[2.0 + 0.2, 2.25 + 0.3]], dtype=F64), rtol=0, atol=1e-15)
    out, abs_speed = tau_sq.clone(), torch.empty_like(speed)
    assert motor_heat(out, speed, joule_coeff=joule, friction_torque=0.1, out=out, abs_speed=abs_speed) is out
    assert torch.equal(out, heat) and torch.equal(abs_speed, speed.abs())


def test_cbf_barrier_clips_and_converts_units() -> None:
    temperature = torch.tensor([40.0, 57.0, 80.0])
    dTdt = torch.tensor([0.01, 0.01, -0.01])  # [K/s]
    values = cbf_barrier(temperature, dTdt, 0.35, CBFConfig())
    expected = torch.tensor([-0.6 + 0.35 * 5.0, -0.6 + 0.35 * 3.0, 0.6 - 0.35 * 5.0])
    assert torch.allclose(values, expected)


def test_a_margin_is_the_barrier_of_motors_that_much_hotter() -> None:
    """With a margin m the barrier at T is the plain one at T + m: its limit and band lie m lower."""
    temperature = torch.tensor([40.0, 54.0, 57.0, 59.0, 80.0])
    dTdt = torch.tensor([0.01, 0.0, 0.01, 0.0, -0.01])  # [K/s]
    values = cbf_barrier(temperature, dTdt, 0.35, CBFConfig(margin=2.0))
    # clip(T + 2) = 55, 56, 59, 61, 65; -60 dT/dt = -0.6, 0, -0.6, 0, 0.6
    expected = torch.tensor([-0.6 + 0.35 * 5.0, 0.35 * 4.0, -0.6 + 0.35 * 1.0, -0.35 * 1.0, 0.6 - 0.35 * 5.0])
    assert torch.allclose(values, expected)
    shifted = CBFConfig(t_max=58.0, t_clip_min=53.0, t_clip_max=63.0)
    assert torch.allclose(values, cbf_barrier(temperature, dTdt, 0.35, shifted))
    assert values[3] < 0 <= float(cbf_barrier(temperature, dTdt, 0.35, CBFConfig())[3])  # 59 C at rest


def test_cbf_config_checks_the_order_of_its_temperatures() -> None:
    expected = r"t_clip_min <= t_max < t_clip_max \[C\], got t_clip_min=55.0, t_max=60.0, t_clip_max=60.0$"
    with pytest.raises(ValueError, match=expected):
        CBFConfig(t_clip_max=60.0)  # T_max at the upper clip: eq. 8 would divide by zero
    with pytest.raises(ValueError, match=r"got t_clip_min=61.0, t_max=60.0, t_clip_max=65.0$"):
        CBFConfig(t_clip_min=61.0)
    with pytest.raises(ValueError, match=r"got margin=5.0, t_max=60.0, t_clip_min=55.0$"):
        CBFConfig(margin=5.0)  # the limit would be the lower clip: no heating allowed at any temperature
    with pytest.raises(ValueError, match=r"got margin=-1.0"):
        CBFConfig(margin=-1.0)
    assert CBFConfig(t_clip_min=60.0).margin == 0.0  # no margin needs no room


def test_overheat_defaults_to_the_barrier_t_max(a1: ThermalParams) -> None:
    net = ThermalNetwork(a1, 1, "cpu", cbf=CBFConfig(t_max=50.0, t_clip_min=45.0, t_clip_max=55.0))
    net.reset(every(1), torch.tensor([[49.5] * 6 + [50.0] * 6]), torch.tensor([25.0]))
    assert net.overheat().tolist() == [[False] * 6 + [True] * 6]
    assert not net.overheat(60.0).any()


# --------------------------------------------------------------------------------------------------
# identification


def test_identification_recovers_parameters(a1: ThermalParams) -> None:
    rng = np.random.default_rng(0)
    groups = parameter_groups(a1)
    assert len(groups) == 13
    true_scales = rng.uniform(0.75, 1.3, len(groups))
    truth = scaled_params(a1, groups, true_scales)
    dt, steps, segment = 2.0, 3000, 60  # 100 min, torques changing every 2 min
    tau = np.repeat(rng.uniform(0, 1, (steps // segment, 12)) * np.tile([4.0, 8.0, 12.0], 4), segment, axis=0)
    speed = np.repeat(rng.uniform(0, 8, (steps // segment, 12)), segment, axis=0)
    net = ThermalNetwork(truth, 1, "cpu", dt=dt, dtype=F64)  # the data come from the env's simulator
    net.reset(every(1), torch.tensor([30.0]), torch.tensor([25.0]))
    temps = [net.motor_temperature[0].clone()]
    for k in range(steps - 1):
        net.step(torch.from_numpy(tau[k : k + 1]), torch.from_numpy(speed[k : k + 1]))
        temps.append(net.motor_temperature[0].clone())
    noise = 0.05  # [K]
    measured = torch.stack(temps).numpy() + rng.normal(0.0, noise, (steps, 12))

    result = fit_thermal_params(np.arange(steps) * dt, measured, tau, speed, 25.0, a1)
    assert result.success
    assert result.rmse < 1.2 * noise and set(result.motor_rmse) == set(a1.motor_names)
    for (name, fitted), true in zip(result.scales.items(), true_scales, strict=True):
        # groups seen only through the unmeasured PC node are identified more loosely
        tolerance = 0.15 if "PC" in name else 0.03
        assert fitted == pytest.approx(true, rel=tolerance), name
    assert result.params.joule_coeff == pytest.approx(truth.joule_coeff, rel=0.01)


def test_identification_of_joule_coeff_alone(a1: ThermalParams) -> None:
    params = one_node()
    truth = params.replace(joule_coeff=0.47)
    net = ThermalNetwork(truth, 1, "cpu", dt=5.0, dtype=F64)
    net.reset(every(1), torch.tensor([30.0]), torch.tensor([25.0]))
    tau = torch.tensor([[8.0]], dtype=F64)
    temps = [float(net.motor_temperature[0, 0])]
    for _ in range(299):
        temps.append(float(net.step(tau, torch.zeros_like(tau))[0][0, 0]))
    result = fit_thermal_params(
        np.arange(300) * 5.0, np.array(temps)[:, None], np.full((300, 1), 8.0), np.zeros((300, 1)), 25.0,
        params, fit=("joule_coeff",),
    )  # fmt: skip
    assert result.params.joule_coeff == pytest.approx(0.47, rel=1e-6) and result.rmse < 1e-6


# --------------------------------------------------------------------------------------------------
# CLI


def test_cli_json_last_line(a1: ThermalParams) -> None:
    completed = subprocess.run(
        [sys.executable, "-m", "legged_thermal.thermal", "--json"], capture_output=True, text=True, check=True
    )
    report = json.loads(completed.stdout.strip().splitlines()[-1])
    assert report["gamma_T"] == pytest.approx(ThermalNetwork(a1, 1, "cpu").gamma_T, rel=1e-6)
    assert report["time_constants_s"] == pytest.approx(time_constants(a1).tolist())
    assert list(report["rest_temperatures_C"]) == list(a1.node_names)
    assert set(report["minutes_to_tmax"]) == {"6", "8", "10", "12"}
    times = [report["minutes_to_tmax"][k] for k in ("8", "10", "12")]
    assert all(t is not None for t in times) and times == sorted(times, reverse=True)
