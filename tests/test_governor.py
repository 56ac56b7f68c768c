"""The run-time thermal governor and its online estimator: closed forms, the estimator against the network
it inverts, hysteresis, monotonicity, the fallbacks in order, its config and flags, and one tiny run."""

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
from legged_thermal.thermal.network import ThermalNetwork
from legged_thermal.thermal.online import EstimatorConfig, OnlineThermalEstimator
from legged_thermal.thermal.params import ThermalParams, load_thermal_params

R, C, K, DRIVER = 2.0, 400.0, 0.4, 1.0  # one motor: [K/W], [J/K], [W/(N m)^2], [W]
DT = 0.1
FROZEN = EstimatorConfig(
    ambient_prior_sd_C=1e-6, joule_scale_prior_sd=1e-6, joule_scale_spread_sd=1e-6, initial_motor_sd_C=1e-6
)
"""An estimator held at its prior (Joule scale 1, ambient 25 C): the governor's law alone."""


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


def synthetic_trace(joule_scale: float, minutes: float, *, quantum: float, dt: float = 0.1):
    """Readings of the A1 network whose motors heat ``joule_scale`` times the model, walking with a torque
    that changes every 30 s (two robots, different torques), quantised to ``quantum`` [C] (0: exact);
    yields
    (readings, tau_rms, joint speed) per step of ``dt``."""
    params = load_thermal_params()
    network = ThermalNetwork(params, 2, "cpu", dt, dtype=torch.float64)
    everyone = torch.ones(2, dtype=torch.bool)
    network.set_env_parameters(everyone, joule_scale=torch.full((2, 12), joule_scale, dtype=torch.float64))
    network.reset(everyone, torch.full((2, 12), 35.0), torch.full((2,), 25.0))
    generator = torch.Generator().manual_seed(0)
    gait = torch.tensor([3.7, 3.6, 6.2, 3.0, 3.5, 5.4, 3.1, 2.3, 5.9, 3.8, 2.0, 6.0], dtype=torch.float64)
    gait = gait * torch.tensor([[1.0], [0.8]], dtype=torch.float64)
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
    """Two robots, 12 s, Joule x 1.5, with telemetry: the result and the MCAP hold the governor's state."""
    from legged_thermal.eval.endurance import evaluate
    from legged_thermal.eval.scenario import Scenario, policy_path
    from legged_thermal.eval.thermal_mismatch import saved_rows
    from legged_thermal.telemetry import read_mcap

    scenario = Scenario(
        minutes=0.2, num_envs=2, backend="mujoco", joule_scale=1.5, warmup_s=1.0, governor=GovernorConfig()
    )
    mcap = tmp_path / "governed.mcap"
    result = evaluate(policy_path("a1_thermal"), scenario, "cpu", mcap=str(mcap), mcap_every=50)
    governor = result["governor"]
    assert result["tripped"] == result["falls"] == result["lay_down"] == 0
    assert governor["scale_mean"] == 1.0 and governor["mode_minutes_mean"]["walk"] == pytest.approx(0.2)
    low, high = governor["config"]["estimator"]["joule_scale_bounds"]
    assert low <= governor["estimate_end"]["joule_scale_pooled"] <= high  # 12 s are too few to tell more
    assert len(governor["trace"]["vx_command"]) == len(result["trace"]["t_min"])
    (row,) = saved_rows(json.dumps(result))  # the mismatch figure's row, drawn from this result
    assert row["policy"] == "a1_thermal" and row["fields"] == {"joule_scale": 1.5} and row["governor"]
    messages = read_mcap(mcap, topics=["/env0/governor"])["/env0/governor"]
    assert len(messages) == 12 and {m["mode"] for _, m in messages} == {"walk"}
    assert messages[-1][1]["command"]["vx"] == 1.0 and len(messages[-1][1]["joule_scale"]) == 12
