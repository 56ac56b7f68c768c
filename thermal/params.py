"""Parameters of a lumped thermal network: nodes, named edges, heat model, and the TOML file they live in.

A network has motor nodes (heated by Joule losses, driver losses and friction), passive nodes (e.g. the
onboard computer, with a constant power) and one boundary node (``ambient``) held at the ambient
temperature. Edges are thermal resistances between two named nodes. :class:`ThermalParams` validates
itself on construction, so ``dataclasses.replace`` (or :meth:`ThermalParams.replace`) gives a checked copy.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from legged_thermal.errors import InputError
from legged_thermal.registry import closest
from legged_thermal.resources import resource_path

EDGE_SEPARATOR = "--"
"""Separator of the two node names in an edge name, e.g. ``"FL_thigh -- FL_calf"``."""

PACKAGED_PARAMS = ("robots", "a1", "thermal.toml")
"""Location of the A1 parameter file inside the ``legged_thermal.resources`` package."""


class ThermalParamsError(InputError):
    """An invalid thermal network: a bad value, node or edge, named in the message."""


@dataclass(frozen=True)
class ThermalEdge:
    """A thermal resistance between two nodes."""

    node_a: str
    """First node name."""
    node_b: str
    """Second node name."""
    resistance: float
    """Thermal resistance [K/W]."""

    @property
    def name(self) -> str:
        """The edge written as in the parameter file, ``"a -- b"``."""
        return f"{self.node_a} {EDGE_SEPARATOR} {self.node_b}"


def parse_edge_name(name: str) -> tuple[str, str]:
    """Split ``"a -- b"`` into its two node names.

    Raises:
        ThermalParamsError: If the name does not hold exactly two non-empty node names.
    """
    parts = [part.strip() for part in name.split(EDGE_SEPARATOR)]
    if len(parts) != 2 or not all(parts) or any(" " in part for part in parts):
        raise ThermalParamsError(
            f"malformed edge name {name!r}: expected two node names joined by ' {EDGE_SEPARATOR} ', "
            f"e.g. 'FL_thigh {EDGE_SEPARATOR} FL_calf'"
        )
    return parts[0], parts[1]


@dataclass(frozen=True)
class ThermalParams:
    """A validated thermal network.

    State order (used everywhere): ``motor_names``, then ``passive_names``, then the boundary node.
    """

    motor_names: tuple[str, ...]
    """Motor nodes, in the project's joint order (A1: FR, FL, RR, RL x hip, thigh, calf)."""
    passive_names: tuple[str, ...]
    """Non-motor capacitive nodes with a constant power (A1: ``("PC",)``)."""
    capacitances: tuple[float, ...]
    """Heat capacity per state node, in ``state_names`` order [J/K]."""
    edges: tuple[ThermalEdge, ...]
    """Thermal resistances between named nodes (the topology)."""
    joule_coeff: float
    """Joule heat per squared RMS torque, Q = k tau_rms^2 [W/(N m)^2]."""
    driver_power: float = 0.0
    """Constant driver heat per motor [W]."""
    friction_torque: float = 0.0
    """Friction torque; friction heat = friction_torque * |joint speed| [N m]."""
    constant_power: tuple[float, ...] = ()
    """Constant heat per passive node, in ``passive_names`` order [W]; empty means all zero."""
    boundary_name: str = "ambient"
    """Name of the boundary node held at the ambient temperature."""
    note: str = ""
    """Provenance (file, estimate or calibrated); informational only."""

    def __post_init__(self) -> None:
        self._validate()

    # ----------------------------------------------------------------------------------------------
    # construction

    @classmethod
    def from_graph(
        cls,
        motors: Sequence[str],
        capacitances: Mapping[str, float],
        resistances: Mapping[str, float],
        *,
        joule_coeff: float,
        passive: Sequence[str] = (),
        driver_power: float = 0.0,
        friction_torque: float = 0.0,
        constant_power: Mapping[str, float] | None = None,
        boundary: str = "ambient",
        note: str = "",
    ) -> ThermalParams:
        """Build a network from node lists and named edges, e.g. ``{"m0 -- ambient": 2.0}``.

        Args:
            motors: Motor node names, in state order.
            capacitances: Heat capacity per state node (every motor and passive node) [J/K].
            resistances: Thermal resistance per edge name ``"a -- b"`` [K/W].
            joule_coeff: Joule coefficient [W/(N m)^2].
            passive: Passive node names, in state order.
            driver_power: Constant heat per motor [W].
            friction_torque: Friction torque for the friction heat [N m].
            constant_power: Constant heat per passive node [W]; missing nodes get 0.
            boundary: Name of the boundary (ambient) node.
            note: Provenance text.

        Raises:
            ThermalParamsError: On any invalid node, edge or value (the message names it).
        """
        state_names = (*motors, *passive)
        for name in capacitances:
            if name not in state_names:
                raise ThermalParamsError(
                    f"capacitance given for unknown node {name!r}{closest(name, list(state_names))}"
                )
        missing = [name for name in state_names if name not in capacitances]
        if missing:
            raise ThermalParamsError(f"no capacitance given for node(s) {', '.join(missing)}")
        power = dict(constant_power or {})
        for name in power:
            if name not in passive:
                raise ThermalParamsError(
                    f"constant power given for {name!r}, which is not a passive node"
                    f"{closest(name, list(passive))}"
                )
        edges: list[ThermalEdge] = []
        for edge_name, resistance in resistances.items():
            node_a, node_b = parse_edge_name(edge_name)
            edges.append(ThermalEdge(node_a, node_b, _as_float(resistance, f"resistance {edge_name!r}")))
        return cls(
            motor_names=tuple(motors),
            passive_names=tuple(passive),
            capacitances=tuple(_as_float(capacitances[n], f"capacitance of {n!r}") for n in state_names),
            edges=tuple(edges),
            joule_coeff=_as_float(joule_coeff, "joule_coeff"),
            driver_power=_as_float(driver_power, "driver_power"),
            friction_torque=_as_float(friction_torque, "friction_torque"),
            constant_power=tuple(_as_float(power.get(n, 0.0), f"constant power of {n!r}") for n in passive),
            boundary_name=boundary,
            note=note,
        )

    def replace(self, **changes: Any) -> ThermalParams:
        """A validated copy with some fields changed, e.g. ``params.replace(joule_coeff=0.35)``."""
        return dataclasses.replace(self, **changes)

    # ----------------------------------------------------------------------------------------------
    # derived views

    @property
    def state_names(self) -> tuple[str, ...]:
        """Capacitive nodes in state order: motors, then passive nodes."""
        return (*self.motor_names, *self.passive_names)

    @property
    def node_names(self) -> tuple[str, ...]:
        """All nodes: motors, passive nodes, then the boundary node."""
        return (*self.state_names, self.boundary_name)

    @property
    def num_motors(self) -> int:
        """Number of motor nodes."""
        return len(self.motor_names)

    @property
    def num_states(self) -> int:
        """Number of capacitive nodes (motors and passive nodes)."""
        return len(self.motor_names) + len(self.passive_names)

    @property
    def node_kinds(self) -> dict[str, str]:
        """Kind of each node, used to group parameters in identification.

        A motor's kind is the part of its name after the last underscore (``FL_calf`` -> ``calf``); a
        passive or boundary node is its own kind (``PC``, ``ambient``).
        """
        kinds = {name: name.rsplit("_", 1)[-1] for name in self.motor_names}
        kinds.update({name: name for name in (*self.passive_names, self.boundary_name)})
        return kinds

    def capacitance_of(self, node: str) -> float:
        """Heat capacity of a state node [J/K]."""
        return self.capacitances[self.state_names.index(node)]

    def resistance_of(self, edge_name: str) -> float:
        """Resistance of the edge ``"a -- b"`` (either order) [K/W]."""
        pair = frozenset(parse_edge_name(edge_name))
        for edge in self.edges:
            if frozenset((edge.node_a, edge.node_b)) == pair:
                return edge.resistance
        raise KeyError(f"no edge {edge_name!r}")

    # ----------------------------------------------------------------------------------------------
    # validation

    def _validate(self) -> None:
        names = self.node_names
        if not self.motor_names:
            raise ThermalParamsError("a thermal network needs at least one motor node")
        seen: set[str] = set()
        for name in names:
            if not name or any(c.isspace() for c in name) or EDGE_SEPARATOR in name:
                raise ThermalParamsError(f"invalid node name {name!r}")
            if name in seen:
                raise ThermalParamsError(f"node {name!r} is declared twice")
            seen.add(name)
        if len(self.capacitances) != self.num_states:
            raise ThermalParamsError(
                f"{len(self.capacitances)} capacitances for {self.num_states} nodes {self.state_names}"
            )
        for name, capacitance in zip(self.state_names, self.capacitances, strict=True):
            if not (math.isfinite(capacitance) and capacitance > 0.0):
                raise ThermalParamsError(f"capacitance of node {name!r} must be > 0 [J/K], got {capacitance}")
        if self.constant_power and len(self.constant_power) != len(self.passive_names):
            raise ThermalParamsError(
                f"{len(self.constant_power)} constant powers for passive nodes {self.passive_names}"
            )
        for label, value in (
            ("joule_coeff", self.joule_coeff),
            ("driver_power", self.driver_power),
            ("friction_torque", self.friction_torque),
            *(
                (f"constant power of {n!r}", p)
                for n, p in zip(self.passive_names, self.constant_power, strict=False)
            ),
        ):
            if not (math.isfinite(value) and value >= 0.0):
                raise ThermalParamsError(f"{label} must be finite and >= 0, got {value}")

        pairs: set[frozenset[str]] = set()
        neighbours: dict[str, set[str]] = {name: set() for name in names}
        for edge in self.edges:
            for node in (edge.node_a, edge.node_b):
                if node not in seen:
                    raise ThermalParamsError(
                        f"edge {edge.name!r} refers to unknown node {node!r}{closest(node, list(names))}"
                    )
            if edge.node_a == edge.node_b:
                raise ThermalParamsError(f"edge {edge.name!r} connects a node to itself")
            pair = frozenset((edge.node_a, edge.node_b))
            if pair in pairs:
                raise ThermalParamsError(f"edge {edge.name!r} is given twice")
            pairs.add(pair)
            if not (math.isfinite(edge.resistance) and edge.resistance > 0.0):
                raise ThermalParamsError(
                    f"resistance of edge {edge.name!r} must be > 0 [K/W], got {edge.resistance}"
                )
            neighbours[edge.node_a].add(edge.node_b)
            neighbours[edge.node_b].add(edge.node_a)

        # Every node must reach the boundary, or its temperature has no steady state.
        reached = {self.boundary_name}
        frontier = [self.boundary_name]
        while frontier:
            for other in neighbours[frontier.pop()] - reached:
                reached.add(other)
                frontier.append(other)
        disconnected = [name for name in self.state_names if name not in reached]
        if disconnected:
            raise ThermalParamsError(
                f"node(s) {', '.join(repr(n) for n in disconnected)} not connected, directly or through "
                f"other nodes, to the boundary node {self.boundary_name!r}"
            )


# --------------------------------------------------------------------------------------------------
# the TOML file

_SECTIONS: dict[str, tuple[str, ...] | None] = {
    "meta": None,  # free-form
    "nodes": ("motors", "passive", "boundary"),
    "capacitance": None,  # node names, checked by from_graph
    "resistance": None,  # edge names, checked by from_graph
    "heat": ("joule_coeff", "driver_power", "friction_torque", "constant_power"),
    "calibration": ("status", "target", "procedure", "date", "joule_coeff", "note"),
}


def default_params_path() -> Path:
    """Path of the packaged A1 parameter file (``legged_thermal.resources/robots/a1/thermal.toml``)."""
    return resource_path(*PACKAGED_PARAMS)


def load_thermal_params(path: str | Path | None = None) -> ThermalParams:
    """Read and validate a thermal parameter file.

    A ``joule_coeff`` in the ``[calibration]`` section replaces ``[heat].joule_coeff``.

    Args:
        path: A TOML file; ``None`` reads the packaged A1 file.

    Raises:
        ThermalParamsError: On a malformed file or an invalid network (the message names the item).
    """
    path = Path(path) if path is not None else default_params_path()
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:  # includes a key given twice
        raise ThermalParamsError(f"{path}: {error}") from error
    try:
        return _params_from_dict(data, source=str(path))
    except ThermalParamsError as error:
        raise ThermalParamsError(f"{path}: {error}") from None


def _params_from_dict(data: Mapping[str, Any], *, source: str) -> ThermalParams:
    for section, value in data.items():
        if section not in _SECTIONS:
            raise ThermalParamsError(f"unknown section [{section}]{closest(section, list(_SECTIONS))}")
        allowed = _SECTIONS[section]
        if not isinstance(value, dict):
            raise ThermalParamsError(f"[{section}] must be a table")
        for key in value if allowed is not None else ():
            if key not in allowed:
                raise ThermalParamsError(f"unknown key {section}.{key}{closest(key, list(allowed))}")
    for section in ("nodes", "capacitance", "resistance", "heat"):
        if section not in data:
            raise ThermalParamsError(f"missing section [{section}]")
    nodes, heat = data["nodes"], data["heat"]
    if "motors" not in nodes:
        raise ThermalParamsError("missing key nodes.motors")
    if "joule_coeff" not in heat:
        raise ThermalParamsError("missing key heat.joule_coeff")
    calibration = data.get("calibration", {})
    joule_coeff = heat["joule_coeff"]
    status = data.get("meta", {}).get("status", "")
    note = f"{source} ({status})" if status else source
    if "joule_coeff" in calibration:
        joule_coeff = calibration["joule_coeff"]
        note += f"; calibrated joule_coeff {joule_coeff} {calibration.get('date', '')}".rstrip()
    return ThermalParams.from_graph(
        motors=_str_list(nodes["motors"], "nodes.motors"),
        passive=_str_list(nodes.get("passive", []), "nodes.passive"),
        boundary=str(nodes.get("boundary", "ambient")),
        capacitances=data["capacitance"],
        resistances=data["resistance"],
        joule_coeff=joule_coeff,
        driver_power=heat.get("driver_power", 0.0),
        friction_torque=heat.get("friction_torque", 0.0),
        constant_power=heat.get("constant_power", {}),
        note=note,
    )


def _str_list(value: Any, key: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        raise ThermalParamsError(f"{key} must be a list of node names")
    return value


def _as_float(value: Any, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ThermalParamsError(f"{label} must be a number, got {value!r}")
    return float(value)


__all__ = [
    "ThermalEdge",
    "ThermalParams",
    "ThermalParamsError",
    "default_params_path",
    "load_thermal_params",
    "parse_edge_name",
]
