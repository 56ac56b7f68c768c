"""The controller's settings: frozen dataclasses, overridden from a TOML file (``--config``) and ``--set
a.b=VALUE`` as every config of the project (:mod:`legged_thermal.config`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from legged_thermal.config import check_fields
from legged_thermal.deploy.safety import SafetyConfig


@dataclass(frozen=True)
class NetworkConfig:
    """Addresses of the A1's low-level link (the SDK's ``udp.h`` defaults)."""

    robot_ip: str = "192.168.123.10"
    robot_port: int = 8007
    local_port: int = 8080


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated robot of ``--robot sim`` (:mod:`legged_thermal.deploy.emulated_robot`)."""

    lockstep: bool = False
    """Simulated time moves with the controller's ticks (deterministic, fast), else real time."""
    model: str = "a1_menagerie"
    """Robot model: ``a1_menagerie`` (Menagerie's, as the sim-to-sim check) or ``a1`` (the project's)."""
    start_pose: str = "lying"
    """``lying`` (folded legs, on its belly) or ``standing`` (the default pose)."""
    latency_ms: float = 0.0
    """One-way delay of every packet, both ways [ms]."""
    jitter_ms: float = 0.0
    """Further delay, uniform in [0, jitter_ms] [ms]."""
    loss: float = 0.0
    """Probability that a packet is lost, each way [-]."""
    noise: bool = True
    """The env's sensor noise on the gyroscope and the joints."""
    payload: float = 3.0
    """Payload on the trunk [kg] (the evaluations' 3 kg)."""
    ambient: float = 25.0
    """[C]"""
    init_temp: float = 35.0
    """Motor temperature at start [C]."""
    seed: int = 0

    def __post_init__(self) -> None:
        check_fields(self, non_negative=("latency_ms", "jitter_ms", "payload"), fraction=("loss",))
        if self.model not in ("a1", "a1_menagerie"):
            raise ValueError(f"emulator.model must be a1 or a1_menagerie, got {self.model!r}")
        if self.start_pose not in ("lying", "standing"):
            raise ValueError(f"emulator.start_pose must be lying or standing, got {self.start_pose!r}")


@dataclass(frozen=True)
class DeployConfig:
    """Everything the controller needs besides ``policy.json``."""

    lowlevel_hz: float = 500.0
    """Rate of the low-level exchange with the robot [Hz] (the SDK's examples: 500 Hz, dt 0.002 s)."""
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)

    def __post_init__(self) -> None:
        check_fields(self, positive=("lowlevel_hz",))
