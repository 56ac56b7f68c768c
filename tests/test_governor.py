"""The run-time thermal governor and its online estimator: closed forms, the prediction and the estimator
against the network they model, hysteresis, monotonicity, the fallbacks in order, slowing down near T_max,
its config and flags, and one tiny run."""

from __future__ import annotations

import json
import math

import pytest
import torch

from legged_thermal.config import ConfigError
from legged_thermal.thermal.governor import (
    LIE,
    STAND,
    WALK,
    GovernorConfig,
    ThermalGovernor,
    load_governor_config,
)
from legged_thermal.thermal.network import ThermalNetwork, conductances
from legged_thermal.thermal.online import EstimatorConfig, OnlineThermalEstimator
from legged_thermal.thermal.params import ThermalParams, load_thermal_params

R, C, K, DRIVER = 2.0, 400.0, 0.4, 1.0  # one motor: [K/W], [J/K], [W/(N m)^2], [W]
DT = 0.1
FROZEN = EstimatorConfig(
    ambient_prior_sd_C=1e-6, joule_scale_prior_sd=1e-6, joule_scale_spread_sd=1e-6, initial_motor_sd_C=1e-6
)
"""An estimator held at its prior (Joule scale 1, ambient 25 C): the governor's law alone."""
A1_GAIT = torch.tensor([3.7, 3.6, 6.2, 3.0, 3.5, 5.4, 3.1, 2.3, 5.9, 3.8, 2.0, 6.0], dtype=torch.float64)
"""RMS torque of each of the A1's motors in a walk [N m] (FR, FL, RR, RL legs, each hip, thigh, calf)."""


def one_node() -> ThermalParams:
    return ThermalParams.from_graph(
        ["m0"], {"m0": C}, {"m0 -- ambient": R}, joule_coeff=K, driver_power=DRIVER
    )


def governor(num_envs: int = 1, **changes: object) -> ThermalGovernor:
    """A one-node governor deciding every control step, readings taken as exact, the heat it holds that
    of the last step (no filter)."""
    changes = {"period_s": DT, "reading_quantum_C": 0.0, "heat_filter_s": 1e-4, **changes}
    config = GovernorConfig(**changes)  # type: ignore[arg-type]
    return ThermalGovernor(one_node(), num_envs, dt=DT, t_max=60.0, gamma_T=0.37, config=config)


def feed(g: ThermalGovernor, temperature: torch.Tensor, tau: float, steps: int) -> list[torch.Tensor]:
    """``steps`` updates with constant readings (N,) [C] and torque [N m]; the scale after each."""
    reading = temperature.view(-1, 1).double()
    torque = torch.full_like(reading, tau)
    return [g.update(reading, torque, torch.zeros_like(reading)).clone() for _ in range(steps)]


def test_prediction_is_the_exact_first_order_response() -> None:
    """One node, constant heat: T(t) = T_ss + (T0 - T_ss) exp(-t / RC), at the horizon's end and in the
    time to T_max (rounded up to the grid)."""
    g = governor(estimator=FROZEN)
    g.reset(torch.ones(1, dtype=torch.bool), torch.tensor([[40.0]]))
    tau, t0, ambient = 10.0, 40.0, 25.0
    feed(g, torch.tensor([t0]), tau, 1)
    steady = ambient + R * (K * tau**2 + DRIVER)
    horizon = g.config.horizon_s
    expected = steady + (t0 - steady) * math.exp(-horizon / (R * C))
    assert float(g.state.predicted_peak_C[0]) == pytest.approx(expected, abs=1e-6)
    reach = -R * C * math.log((steady - 60.0) / (steady - t0))  # [s]
    step = g.config.time_to_limit_step_s
    assert float(g.minutes_to_t_max()[0]) == pytest.approx(math.ceil(reach / step) * step / 60.0)
    feed(g, torch.tensor([t0]), 0.0, 1)  # no torque: the steady state 27 C is under T_max
    assert math.isinf(float(g.minutes_to_t_max()[0]))


def a1_network(num_envs: int, dt: float) -> ThermalNetwork:
    """The A1's 13-node network (12 motors and the PC), float64, stepping every ``dt`` [s]."""
    return ThermalNetwork(load_thermal_params(), num_envs, "cpu", dt, dtype=torch.float64)


def a1_governor(network: ThermalNetwork, **changes: object) -> ThermalGovernor:
    """A governor of ``network``'s robots, parameters, T_max and gamma_T, deciding every step of it."""
    config = GovernorConfig(**{"period_s": network.dt, **changes})  # type: ignore[arg-type]
    return ThermalGovernor(
        network.params,
        network.num_envs,
        dt=network.dt,
        t_max=network.cbf.t_max,
        gamma_T=network.gamma_T,
        config=config,
    )


def horizon_times(g: ThermalGovernor) -> list[float]:
    """The points of the governor's prediction [s], evenly spaced over its horizon."""
    points = g.config.horizon_points
    return [g.config.horizon_s * (k + 1) / points for k in range(points)]


def integrate(
    network: ThermalNetwork,
    start: torch.Tensor,
    ambient: torch.Tensor,
    tau: torch.Tensor,
    speed: torch.Tensor,
    times: list[float],
) -> torch.Tensor:
    """Motor temperatures (N, P, M) [C] at ``times`` (P,) [s] of ``network`` stepped at its own dt from the
    node temperatures ``start`` (N, n) [C] at the ambient (N,) [C], torque and joint speed (N, M) held."""
    m = network.params.num_motors
    network.reset(torch.ones(network.num_envs, dtype=torch.bool), start[:, :m], ambient, start[:, m:])
    temperatures, steps = [], 0
    for t in times:
        for _ in range(round(t / network.dt) - steps):
            network.step(tau, speed)
        steps = round(t / network.dt)
        temperatures.append(network.motor_temperature.clone())
    return torch.stack(temperatures, dim=1)


def barrier_violation(
    g: ThermalGovernor, now: torch.Tensor, ahead: torch.Tensor, times: list[float]
) -> torch.Tensor:
    """The violation v of the governor's barrier (N,) [K]: the largest over motors and points of
    T(t + tau) - T_lim + exp(-gamma_T tau) (T_lim - T(t)), from the motors now (N, M) [C] and at the
    points ``ahead`` (N, P, M) [C] of ``times`` (P,) [s]."""
    t_lim = g.t_max - g.config.margin_C
    decay = torch.exp(-g.gamma_T * torch.tensor(times, dtype=torch.float64) / 60.0).view(1, -1, 1)
    return (ahead - t_lim + decay * (t_lim - now.unsqueeze(1))).amax(dim=(1, 2))


def test_prediction_is_the_network_integrated_with_its_coupling() -> None:
    """The A1's network, twelve robots: robot i's motor i at 56 C, the others at 40 C, walking. Each
    robot's predicted peak and barrier violation over the 2-minute horizon are those of the network
    stepped every 0.1 s from the governor's start state, and its time to T_max that of the network stepped
    every 30 s (exact for held heat). The hot motor gives heat to its cooler neighbours: alone with its
    edge to the ambient (the one-node closed form) it would be more than 0.5 K off at 2 minutes."""
    network = a1_network(12, DT)
    g = a1_governor(network, estimator=FROZEN, reading_quantum_C=0.0, heat_filter_s=1e-4)
    reading = 40.0 + 16.0 * torch.eye(12, dtype=torch.float64)
    tau = (1.2 * A1_GAIT).expand(12, 12)
    speed = torch.full((12, 12), 3.0, dtype=torch.float64)
    g.reset(torch.ones(12, dtype=torch.bool), reading)
    g.update(reading, tau, speed)
    start = g.start_state(reading)
    assert torch.equal(start[:, :12], reading)
    ambient = torch.full((12,), FROZEN.ambient_prior_C, dtype=torch.float64)

    times = horizon_times(g)
    ahead = integrate(network, start, ambient, tau, speed, times)
    assert g.state.predicted_peak_C.tolist() == pytest.approx(ahead.amax(dim=(1, 2)).tolist(), abs=1e-8)
    violation = barrier_violation(g, reading, ahead, times)
    assert g.state.violation_C.tolist() == pytest.approx(violation.tolist(), abs=1e-8)

    params = network.params
    _, to_ambient = conductances(params)
    rate = to_ambient[:12] / torch.tensor(params.capacitances[:12], dtype=torch.float64)  # [1/s]
    heat = params.joule_coeff * tau.square() + params.friction_torque * speed + params.driver_power
    steady = ambient.unsqueeze(1) + heat / to_ambient[:12]
    alone = steady + (reading - steady) * torch.exp(-rate * times[-1])
    assert torch.all((alone.diagonal() - ahead[:, -1].diagonal()).abs() > 0.5)

    step = g.config.time_to_limit_step_s
    limit_times = [step * (k + 1) for k in range(round(g.config.time_to_limit_max_min * 60.0 / step))]
    hottest = integrate(a1_network(12, step), start, ambient, tau, speed, limit_times).amax(dim=2)
    reached = hottest >= g.t_max
    expected = [limit_times[int(r.int().argmax())] / 60.0 if r.any() else math.inf for r in reached]
    assert any(math.isfinite(minutes) for minutes in expected)
    assert g.minutes_to_t_max().tolist() == pytest.approx(expected)


def synthetic_trace(
    joule_scale: float, minutes: float, *, quantum: float, dt: float = 0.1, ambient: float = 25.0
):
    """Readings of the A1 network whose motors heat ``joule_scale`` times the model, walking with a torque
    that changes every 30 s (two robots, different torques) at ``ambient`` [C], quantised to ``quantum``
    [C] (0: exact); yields (readings, tau_rms, joint speed) per step of ``dt``."""
    params = load_thermal_params()
    network = ThermalNetwork(params, 2, "cpu", dt, dtype=torch.float64)
    everyone = torch.ones(2, dtype=torch.bool)
    network.set_env_parameters(everyone, joule_scale=torch.full((2, 12), joule_scale, dtype=torch.float64))
    network.reset(everyone, torch.full((2, 12), 35.0), torch.full((2,), ambient))
    generator = torch.Generator().manual_seed(0)
    gait = A1_GAIT * torch.tensor([[1.0], [0.8]], dtype=torch.float64)
    speed = torch.full((2, 12), 3.0, dtype=torch.float64)

    def read(temperature: torch.Tensor) -> torch.Tensor:
        return torch.round(temperature / quantum) * quantum if quantum > 0.0 else temperature.clone()

    yield read(network.motor_temperature), None, None
    for k in range(round(minutes * 60.0 / dt)):
        if k % round(30.0 / dt) == 0:
            pace = 0.8 + 0.4 * torch.rand(2, 1, generator=generator, dtype=torch.float64)
        tau = gait * pace
        temperature, _ = network.step(tau, speed)
        yield read(temperature), tau, speed


@pytest.mark.parametrize(
    ("joule_scale", "quantum", "pooled", "calves", "every"),
    [(1.5, 0.0, 0.002, 0.002, 0.01), (0.7, 0.0, 0.002, 0.005, 0.01), (1.5, 1.0, 0.02, 0.03, 0.12)],
)
def test_estimator_recovers_the_joule_scale_of_the_network(
    joule_scale: float, quantum: float, pooled: float, calves: float, every: float
) -> None:
    """Five minutes of readings of the network with every motor's Joule coefficient scaled. Exact
    readings: the estimator inverts the network (its priors aside). Readings in whole degrees at x 1.5:
    the pooled estimate within 2 %, the calves' (the motors that heat most) within 3 %, every motor
    within 12 % (the thighs, at 2 N m, barely heat). The ambient within 1 K."""
    trace = synthetic_trace(joule_scale, 5.0, quantum=quantum)
    readings, _, _ = next(trace)
    estimator = OnlineThermalEstimator(load_thermal_params(), 2, dt=0.1)
    estimator.reset(torch.ones(2, dtype=torch.bool), readings)
    for readings, tau, speed in trace:
        estimator.update(readings, tau, speed)
    assert estimator.joule_scale_pooled.tolist() == pytest.approx([joule_scale] * 2, rel=pooled)
    calf = estimator.joule_scale[:, 2::3].flatten().tolist()
    assert calf == pytest.approx([joule_scale] * 8, rel=calves)
    assert estimator.joule_scale.flatten().tolist() == pytest.approx([joule_scale] * 24, rel=every)
    assert estimator.ambient.tolist() == pytest.approx([25.0, 25.0], abs=1.0)


@pytest.mark.parametrize(("ambient", "joule_scale"), [(35.0, 1.5), (15.0, 0.7)])
def test_governor_estimates_the_ambient_and_predicts_with_its_estimates(
    ambient: float, joule_scale: float
) -> None:
    """Five minutes of whole-degree readings of the network at an ambient 10 K from the estimator's prior,
    its motors heating ``joule_scale`` times the model: the governor's ambient comes within 1 K of the
    true one. Its prediction then is the network's integration with the ambient and Joule scales it
    estimated, from its start state."""
    prior = GovernorConfig().estimator.ambient_prior_C
    assert abs(ambient - prior) >= 10.0
    dt = 1.0
    trace = synthetic_trace(joule_scale, 5.0, quantum=1.0, dt=dt, ambient=ambient)
    readings, _, _ = next(trace)
    network = a1_network(2, dt)
    g = a1_governor(network, heat_filter_s=1e-4)  # the heat held: the last step's
    g.reset(torch.ones(2, dtype=torch.bool), readings)
    for readings, tau, speed in trace:
        g.update(readings, tau, speed)
    assert g.state.ambient_C.tolist() == pytest.approx([ambient] * 2, abs=1.0)

    network.set_env_parameters(torch.ones(2, dtype=torch.bool), joule_scale=g.state.joule_scale)
    start, times = g.start_state(readings), horizon_times(g)
    ahead = integrate(network, start, g.state.ambient_C, tau, speed, times)
    assert g.state.predicted_peak_C.tolist() == pytest.approx(ahead.amax(dim=(1, 2)).tolist(), abs=1e-8)
    violation = barrier_violation(g, start[:, :12], ahead, times)
    assert g.state.violation_C.tolist() == pytest.approx(violation.tolist(), abs=1e-8)


def torque_for(violation: float, temperature: float) -> float:
    """The torque [N m] at which a frozen one-node governor reading ``temperature`` [C] sees the barrier
    violation ``violation`` [K] (bisection: the violation grows with the torque)."""

    def violation_at(tau: float) -> float:
        g = governor(estimator=FROZEN, time_to_limit_max_min=1.0)
        g.reset(torch.ones(1, dtype=torch.bool), torch.tensor([[temperature]]))
        feed(g, torch.tensor([temperature]), tau, 1)
        return float(g.state.violation_C[0])

    lo, hi = 0.0, 30.0
    for _ in range(30):
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if violation_at(mid) < violation else (lo, mid)
    return lo


def test_hysteresis_holds_the_scale_near_the_threshold() -> None:
    """Constant inputs, one after the other: a violation of 1 K slows down; one inside the band
    (-hysteresis, 0] holds the scale exactly, however long; one below the band speeds up again. The
    scale changes direction once, with a flat stretch between."""
    temperature, hysteresis = 55.0, GovernorConfig().hysteresis_C
    g = governor(estimator=FROZEN)
    g.reset(torch.ones(1, dtype=torch.bool), torch.tensor([[temperature]]))
    reading = torch.tensor([temperature])
    down = torch.stack(feed(g, reading, torque_for(1.0, temperature), 200)).flatten()
    band = torch.stack(feed(g, reading, torque_for(-hysteresis / 2.0, temperature), 300)).flatten()
    assert -hysteresis < float(g.state.violation_C[0]) <= 0.0
    up = torch.stack(feed(g, reading, torque_for(-hysteresis - 0.2, temperature), 200)).flatten()
    assert torch.all(down.diff() < 0.0) and float(down[-1]) < 1.0
    assert torch.all(band == down[-1])
    assert torch.all(up.diff() > 0.0) and float(up[-1]) < 1.0


def test_scale_is_monotone_in_temperature() -> None:
    """Robots alike but for their readings: after 20 s, the hotter a robot, the lower its scale."""
    temperatures = torch.arange(48.0, 59.5, 0.5)
    g = governor(len(temperatures), estimator=FROZEN)
    g.reset(torch.ones(len(temperatures), dtype=torch.bool), temperatures.view(-1, 1))
    scale = feed(g, temperatures, 8.0, 200)[-1]
    assert torch.all(scale.diff() <= 0.0) and float(scale[0]) == 1.0 and float(scale[-1]) < 1.0


def run_hot(g: ThermalGovernor, seconds: float) -> tuple[list[int], list[float], list[int]]:
    """A motor held at 58.5 C under 12 N m for ``seconds``: the mode and scale after each update, and the
    updates at which the mode changed."""
    g.reset(torch.ones(1, dtype=torch.bool), torch.tensor([[58.5]]))
    modes, scales = [], []
    for _ in range(round(seconds / DT)):
        scales.append(float(g.update(torch.tensor([[58.5]]), torch.tensor([[12.0]]), torch.zeros(1, 1))[0]))
        modes.append(int(g.state.mode[0]))
    return modes, scales, [k for k in range(1, len(modes)) if modes[k] != modes[k - 1]]


def test_fallbacks_come_in_order_and_walking_resumes_once_cooled() -> None:
    """Hot and heating, with ``stand``: the scale falls to its floor, then the robot stands, then lies
    down, each after the fallback delay; cooled by the resume margin under T_lim and under the 58.5 C at
    which it stopped walking, it walks again at the floor. A motor within the emergency margin of T_max
    lies down at once."""
    cfg = GovernorConfig(stand=True)
    g = governor(estimator=FROZEN, stand=True)
    modes, scales, changes = run_hot(g, 40.0)
    assert [modes[k] for k in changes] == [STAND, LIE]
    floor_at = next(k for k, s in enumerate(scales) if s <= cfg.min_scale)
    assert floor_at * DT == pytest.approx((1.0 - cfg.min_scale) / cfg.max_rate, abs=0.1)
    assert (changes[0] - floor_at) * DT == pytest.approx(cfg.fallback_delay_s, abs=2 * DT)
    assert (changes[1] - changes[0]) * DT == pytest.approx(cfg.fallback_delay_s, abs=2 * DT)
    assert scales[-1] == 0.0
    not_yet = 60.0 - cfg.margin_C - cfg.resume_margin_C - 0.1  # under T_lim by the margin, not under 58.5
    g.update(torch.tensor([[not_yet]]), torch.tensor([[0.0]]), torch.zeros(1, 1))
    assert int(g.state.mode[0]) == LIE
    cool = 58.5 - cfg.resume_margin_C - 0.1
    scale = g.update(torch.tensor([[cool]]), torch.tensor([[0.0]]), torch.zeros(1, 1))
    assert int(g.state.mode[0]) == WALK and float(scale[0]) == cfg.min_scale
    hot = 60.0 - cfg.emergency_margin_C
    g.update(torch.tensor([[hot]]), torch.tensor([[0.0]]), torch.zeros(1, 1))
    assert int(g.state.mode[0]) == LIE


def test_without_standing_the_slowest_walk_falls_back_to_lying_down() -> None:
    """``stand`` off: one fallback delay after the scale reaches its floor, the robot lies down."""
    cfg = GovernorConfig()
    assert not cfg.stand
    g = governor(estimator=FROZEN)
    modes, scales, changes = run_hot(g, 30.0)
    assert [modes[k] for k in changes] == [LIE]
    floor_at = next(k for k, s in enumerate(scales) if s <= cfg.min_scale)
    assert (changes[0] - floor_at) * DT == pytest.approx(cfg.fallback_delay_s, abs=2 * DT)


def test_closed_loop_keeps_a_motor_under_t_max_without_chatter() -> None:
    """One node heated k (v tau_1)^2 at speed v, 50 % more than the model, read in whole degrees: 30
    minutes from 35 C at a command that would settle at 80 C. The motor stays under T_max and ends near
    T_lim, walking all the while; the scale changes direction rarely; the estimate finds the 50 %."""
    dt, params = 0.1, one_node()
    network = ThermalNetwork(params, 1, "cpu", dt, dtype=torch.float64)
    everyone = torch.ones(1, dtype=torch.bool)
    network.set_env_parameters(everyone, joule_scale=torch.full((1, 1), 1.5, dtype=torch.float64))
    network.reset(everyone, torch.full((1, 1), 35.0), torch.full((1,), 25.0))
    config = GovernorConfig(period_s=1.0)  # ten steps' mean torque per decision
    g = ThermalGovernor(params, 1, dt=dt, t_max=60.0, gamma_T=0.37, config=config)
    g.reset(everyone, torch.round(network.motor_temperature))
    tau_full = math.sqrt((80.0 - 25.0 - R * DRIVER) / (R * K * 1.5))
    scale, scales, hottest = torch.ones(1), [], 0.0
    for _ in range(round(30 * 60.0 / dt)):
        tau = (tau_full * scale).view(1, 1).double()
        temperature, _ = network.step(tau, torch.zeros_like(tau))
        hottest = max(hottest, float(temperature[0, 0]))
        scale = g.update(torch.round(temperature), tau, torch.zeros_like(tau))
        scales.append(float(scale[0]))
    assert hottest < 60.0 and float(network.motor_temperature[0, 0]) > 60.0 - config.margin_C - 1.5
    assert min(scales) > config.min_scale and scales[0] == 1.0
    steps = torch.tensor(scales).diff()
    moving = steps[steps != 0.0]
    assert int((moving[1:] * moving[:-1] < 0).sum()) <= 20
    assert float(g.state.joule_scale_pooled[0]) == pytest.approx(1.5, rel=0.05)


def test_twelve_motors_near_t_max_slow_down_and_stay_under_it() -> None:
    """The A1's network from 55 C, its hardest-working motor (a calf) at 57 C, read in whole degrees,
    walking with 1.5 times the gait, torques and joint speeds in proportion to the command. Ungoverned, the
    calf passes T_max within 2 minutes; governed with the shipped parameters, every motor stays under
    T_max and the robot walks all the while, slower: its scale falls below 1, not to the floor."""
    dt, seconds = 0.1, 120.0
    tau_full = (1.5 * A1_GAIT).view(1, 12)
    speed_full = torch.full((1, 12), 3.0, dtype=torch.float64)
    start = torch.full((1, 12), 55.0, dtype=torch.float64)
    start[0, int(A1_GAIT.argmax())] = 57.0
    everyone = torch.ones(1, dtype=torch.bool)

    def network_from_start() -> ThermalNetwork:
        network = a1_network(1, dt)
        network.reset(everyone, start, torch.full((1,), 25.0))
        return network

    free = network_from_start()
    ungoverned = max(float(free.step(tau_full, speed_full)[0].max()) for _ in range(round(seconds / dt)))
    network = network_from_start()
    g = a1_governor(network)
    assert g.config == load_governor_config()  # deciding every 0.1 s
    g.reset(everyone, torch.round(network.motor_temperature))
    scale, scales, modes, hottest = torch.ones(1, dtype=torch.float64), [], set(), 0.0
    for _ in range(round(seconds / dt)):
        tau, speed = tau_full * scale.view(1, 1), speed_full * scale.view(1, 1)
        temperature, _ = network.step(tau, speed)
        hottest = max(hottest, float(temperature.max()))
        scale = g.update(torch.round(temperature), tau, speed)
        scales.append(float(scale[0]))
        modes.add(int(g.state.mode[0]))
    assert ungoverned > g.t_max > hottest
    assert modes == {WALK}
    assert g.config.min_scale < min(scales) < 1.0 and scales[-1] < 1.0


def test_config_file_and_overrides() -> None:
    """The packaged file is the dataclass's defaults; overrides are strict, with did-you-mean."""
    assert load_governor_config() == GovernorConfig()
    assert load_governor_config(None, ["estimator.forgetting_s=600"]).estimator.forgetting_s == 600.0
    with pytest.raises(ConfigError, match="did you mean 'margin_C'"):
        load_governor_config(None, ["margn_C=1.5"])
    with pytest.raises(ConfigError, match="min_scale"):
        load_governor_config(None, ["min_scale=1.5"])
    with pytest.raises(ConfigError, match="emergency_margin_C"):
        load_governor_config(None, ["emergency_margin_C=2.0"])


def test_endurance_with_the_governor_end_to_end(tmp_path) -> None:
    """Two robots, 12 s, Joule x 1.5, from 1.5 K under T_max, with telemetry: the governor slows them
    down, walking; the result and the MCAP hold its state."""
    from legged_thermal.cli import policy_path
    from legged_thermal.eval.endurance import evaluate
    from legged_thermal.eval.scenario import Scenario
    from legged_thermal.eval.thermal_mismatch import saved_rows
    from legged_thermal.telemetry import read_mcap

    scenario = Scenario(
        minutes=0.2,
        num_envs=2,
        backend="mujoco",
        joule_scale=1.5,
        init_temp=58.5,
        warmup_s=1.0,
        governor=GovernorConfig(),
    )
    mcap = tmp_path / "governed.mcap"
    result = evaluate(policy_path("a1_thermal"), scenario, "cpu", mcap=str(mcap), mcap_every=50)
    governor = result["governor"]
    assert 0.0 < result["t_protect_C"] - scenario.init_temp <= 1.5
    assert result["tripped"] == result["falls"] == result["lay_down"] == 0
    assert governor["scale_mean"] < 1.0 and governor["mode_minutes_mean"]["walk"] == pytest.approx(0.2)
    assert governor["trace"]["vx_command"][0] == scenario.vx > governor["trace"]["vx_command"][-1]
    low, high = governor["config"]["estimator"]["joule_scale_bounds"]
    assert low <= governor["estimate_end"]["joule_scale_pooled"] <= high  # 12 s are too few to tell more
    assert len(governor["trace"]["vx_command"]) == len(result["trace"]["t_min"])
    (row,) = saved_rows(json.dumps(result))  # the mismatch figure's row, drawn from this result
    fields = {"joule_scale": 1.5, "init_temp": scenario.init_temp}
    assert row["policy"] == "a1_thermal" and row["fields"] == fields and row["governor"]
    messages = read_mcap(mcap, topics=["/env0/governor"])["/env0/governor"]
    assert len(messages) == 12 and {m["mode"] for _, m in messages} == {"walk"}
    assert messages[-1][1]["command"]["vx"] == 1.0 and len(messages[-1][1]["joule_scale"]) == 12
    assert messages[-1][1]["scale"] < 1.0
