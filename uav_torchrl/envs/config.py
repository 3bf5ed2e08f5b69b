"""The validated parameter set of the UAV data-collection environment (SPEC section 2).

Every field name is part of the contract shared with configs, checks and plots. Defaults are the
paper's Table I. Each out-of-range value raises a ``ValueError`` naming the field and its range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from uav_torchrl.errors import ConfigError

# A range is (low, high, low inclusive, high inclusive).
_UNIT = (0.0, 1.0, True, True)


@dataclass(frozen=True)
class UAVEnvConfig:
    """Physical and task parameters. Units: metres, seconds, watts, joules, hertz, bits."""

    n_sensors: int = 20
    max_sensors: int | None = None
    area_size: float = 200.0
    dc_position: tuple[float, float] = (0.0, 160.0)
    sensor_positions: tuple[tuple[float, float], ...] | None = None
    task_seed: int = 0
    sample_rate: float = 0.1
    horizon: int = 100
    slot_duration: float = 0.5
    schedule_duration: float = 0.25
    altitude: float = 100.0
    max_speed: float = 20.0
    max_turn: float = math.pi / 3
    tx_power: float = 1.0
    sensor_tx_power: float = 0.05
    bandwidth: float = 5e6
    los_a: float = 11.95
    los_b: float = 0.14
    ref_gain_db: float = -60.0
    nlos_attenuation: float = 0.2
    path_loss_exponent: float = 2.3
    noise_dbm: float = -100.0
    snr_threshold_db: float = 2.0
    packet_bits: float = 10240.0
    rotors: int = 4
    blade_drag: float = 0.012
    thrust_coef: float = 0.302
    solidity: float = 0.0955
    air_density: float = 1.293
    disc_area: float = 0.0314
    fuselage_drag_ratio: float = 0.834
    induced_power_factor: float = 0.131
    fuselage_area: float = 0.1
    mass: float = 2.0
    gravity: float = 9.8
    energy_low: float = 1e3
    energy_resume: float = 3e3
    battery_capacity: float = 6e3
    initial_energy: float | None = None
    solar_prob: float = 0.7
    solar_efficiency: float = 0.4
    panel_area: float = 0.14
    solar_irradiance: float = 1367.0
    atm_max_transmittance: float = 0.8978
    atm_extinction: float = 0.2804
    scale_height: float = 8000.0
    aoi_weight: float = 1.0
    energy_weight: float = 10.0
    initial_aoi: float = 0.0

    def __post_init__(self) -> None:
        _coerce_sequences(self)
        for name in _INT_FIELDS:
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
                raise ConfigError(name, value, "an integer")
        for name, rng in _RANGES.items():
            _check_range(name, getattr(self, name), *rng)
        self._check_relations()

    # -- derived values ---------------------------------------------------------------------------
    @property
    def n_max(self) -> int:
        """Padded sensor count ``N_max`` (``max_sensors`` or ``n_sensors``)."""
        return self.n_sensors if self.max_sensors is None else self.max_sensors

    @property
    def e_init(self) -> float:
        """Battery level at reset (J)."""
        return self.battery_capacity if self.initial_energy is None else self.initial_energy

    @property
    def observation_dim(self) -> int:
        """Length of the flat ``"observation"`` vector: ``2 (N_max + 1) + 5 N_max + 6``."""
        return 7 * self.n_max + 8

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> UAVEnvConfig:
        """Builds a config from a mapping, naming any unknown key and the known ones."""
        known = {f.name for f in dataclasses.fields(cls) if f.init}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"UAVEnvConfig: unknown field(s) {unknown}; allowed: {sorted(known)}")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-friendly dict of the init fields (sequences as lists)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        out["dc_position"] = list(self.dc_position)
        if self.sensor_positions is not None:
            out["sensor_positions"] = [list(p) for p in self.sensor_positions]
        return out

    def _check_relations(self) -> None:
        if self.max_sensors is not None and self.max_sensors < self.n_sensors:
            raise ValueError(
                f"max_sensors={self.max_sensors} out of range: must be null or >= n_sensors "
                f"({self.n_sensors})"
            )
        if self.schedule_duration >= self.slot_duration:
            raise ValueError(
                f"schedule_duration={self.schedule_duration} out of range: must be in "
                f"[0, slot_duration={self.slot_duration})"
            )
        if not self.energy_low <= self.energy_resume <= self.battery_capacity:
            raise ValueError(
                "energy thresholds out of range: need 0 <= energy_low <= energy_resume <= "
                f"battery_capacity, got energy_low={self.energy_low}, energy_resume="
                f"{self.energy_resume}, battery_capacity={self.battery_capacity}"
            )
        if self.initial_energy is not None:
            _check_range(
                "initial_energy", self.initial_energy, 0.0, self.battery_capacity, True, True
            )
        self._check_point("dc_position", self.dc_position)
        if self.sensor_positions is not None:
            if len(self.sensor_positions) != self.n_sensors:
                raise ValueError(
                    f"sensor_positions has {len(self.sensor_positions)} entries: must have "
                    f"n_sensors={self.n_sensors} [x, y] pairs"
                )
            for i, p in enumerate(self.sensor_positions):
                self._check_point(f"sensor_positions[{i}]", p)

    def _check_point(self, name: str, point: Sequence[float]) -> None:
        if len(point) != 2 or not all(0.0 <= float(c) <= self.area_size for c in point):
            raise ValueError(
                f"{name}={list(point)} out of range: must be an [x, y] pair inside "
                f"[0, area_size={self.area_size}]^2"
            )


def _coerce_sequences(cfg: UAVEnvConfig) -> None:
    """Turns list-valued fields (as YAML gives them) into tuples, so the config stays hashable."""
    dc = tuple(float(c) for c in cfg.dc_position)
    object.__setattr__(cfg, "dc_position", dc)
    if cfg.sensor_positions is not None:
        try:
            pos = tuple(tuple(float(c) for c in p) for p in cfg.sensor_positions)
        except TypeError as err:
            raise ValueError("sensor_positions must be a list of [x, y] pairs or null") from err
        object.__setattr__(cfg, "sensor_positions", pos)


def _check_range(
    name: str, value: Any, low: float, high: float, low_in: bool, high_in: bool
) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(name, value, "a number")
    ok_low = value >= low if low_in else value > low
    ok_high = value <= high if high_in else value < high
    if not (ok_low and ok_high and math.isfinite(value)):
        lo, hi = ("[" if low_in else "("), ("]" if high_in else ")")
        raise ConfigError(name, value, f"{lo}{low:g}, {high:g}{hi}")


def _int_range(low: int) -> tuple[float, float, bool, bool]:
    return (float(low), math.inf, True, False)


_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "n_sensors": _int_range(1),
    "area_size": (0.0, math.inf, False, False),
    "sample_rate": (0.0, math.inf, True, False),
    "horizon": _int_range(1),
    "slot_duration": (0.0, math.inf, False, False),
    "schedule_duration": (0.0, math.inf, True, False),
    "altitude": (0.0, math.inf, False, False),
    "max_speed": (0.0, math.inf, False, False),
    "max_turn": (0.0, math.pi, False, True),
    "tx_power": (0.0, math.inf, False, False),
    "sensor_tx_power": (0.0, math.inf, False, False),
    "bandwidth": (0.0, math.inf, False, False),
    "los_a": (0.0, math.inf, False, False),
    "los_b": (0.0, math.inf, False, False),
    "ref_gain_db": (-math.inf, math.inf, False, False),
    "nlos_attenuation": (0.0, 1.0, False, True),
    "path_loss_exponent": (0.0, math.inf, False, False),
    "noise_dbm": (-math.inf, math.inf, False, False),
    "snr_threshold_db": (-math.inf, math.inf, False, False),
    "packet_bits": (0.0, math.inf, False, False),
    "rotors": _int_range(1),
    "blade_drag": (0.0, math.inf, True, False),
    "thrust_coef": (0.0, math.inf, False, False),
    "solidity": (0.0, math.inf, False, False),
    "air_density": (0.0, math.inf, False, False),
    "disc_area": (0.0, math.inf, False, False),
    "fuselage_drag_ratio": (0.0, math.inf, True, False),
    "induced_power_factor": (0.0, math.inf, True, False),
    "fuselage_area": (0.0, math.inf, True, False),
    "mass": (0.0, math.inf, False, False),
    "gravity": (0.0, math.inf, True, False),
    "energy_low": (0.0, math.inf, True, False),
    "energy_resume": (0.0, math.inf, True, False),
    "battery_capacity": (0.0, math.inf, False, False),
    "solar_prob": _UNIT,
    "solar_efficiency": _UNIT,
    "panel_area": (0.0, math.inf, True, False),
    "solar_irradiance": (0.0, math.inf, True, False),
    "atm_max_transmittance": _UNIT,
    "atm_extinction": (0.0, math.inf, True, False),
    "scale_height": (0.0, math.inf, False, False),
    "aoi_weight": (0.0, math.inf, True, False),
    "energy_weight": (0.0, math.inf, True, False),
    "initial_aoi": (0.0, math.inf, True, False),
}
_INT_FIELDS = ("n_sensors", "max_sensors", "horizon", "rotors", "task_seed")
