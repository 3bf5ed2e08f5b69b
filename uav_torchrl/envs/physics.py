"""Channel, propulsion and solar models as pure functions of tensors (paper section II).

Every function works elementwise on tensors of any shape (floats broadcast). Equation names are the
paper's ``\\label``s. The env calls these in its step; tests check them against closed forms.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from uav_torchrl.envs.config import UAVEnvConfig


def db_to_linear(db: float) -> float:
    """Power ratio of a value in dB."""
    return 10.0 ** (db / 10.0)


def dbm_to_watt(dbm: float) -> float:
    """Power in watts of a value in dBm."""
    return 10.0 ** ((dbm - 30.0) / 10.0)


def rotor_thrust(speed: Tensor, accel: Tensor, cfg: UAVEnvConfig) -> Tensor:
    """Thrust of each rotor ``T_h`` (N), ``eq:Thrust_rotor``; ``speed`` m/s, ``accel`` m/s^2."""
    drag = cfg.mass * accel + 0.5 * cfg.air_density * speed.square() * cfg.fuselage_area
    return torch.sqrt(drag.square() + (cfg.mass * cfg.gravity) ** 2) / cfg.rotors


def propulsion_power(speed: Tensor, accel: Tensor, cfg: UAVEnvConfig) -> Tensor:
    """Propulsion power ``P_c^p`` (W) of the rotary-wing UAV, ``eq:Energy_Consumption``.

    ``speed`` is the start-of-slot speed ``v_s(t)``; ``accel`` is ``a_c = (v(t+1) - v(t)) / tau0``.
    Gives 172.39 W when hovering with the Table I defaults.
    """
    rho, area, v2 = cfg.air_density, cfg.disc_area, speed.square()
    thrust = rotor_thrust(speed, accel, cfg)
    profile = (
        cfg.blade_drag
        / 8.0
        * (thrust / (cfg.thrust_coef * rho * area) + 3.0 * v2)
        * torch.sqrt(thrust * rho * cfg.solidity**2 * area / cfg.thrust_coef)
    )
    parasite = 0.5 * cfg.fuselage_drag_ratio * rho * cfg.solidity * area * v2 * speed
    induced_velocity = torch.sqrt(
        torch.sqrt(thrust.square() / (4.0 * rho**2 * area**2) + v2.square() / 4.0) - v2 / 2.0
    )
    induced = (1.0 + cfg.induced_power_factor) * thrust * induced_velocity
    return cfg.rotors * (profile + parasite + induced)


def los_probability(horizontal_dist: Tensor, cfg: UAVEnvConfig) -> Tensor:
    """LoS probability ``p^LoS`` between the UAV and a ground node (the equation after
    ``eq:channel_gain``), at elevation ``(180 / pi) * arcsin(H / d)`` degrees."""
    dist = torch.sqrt(horizontal_dist.square() + cfg.altitude**2)
    elevation_deg = torch.rad2deg(torch.asin(cfg.altitude / dist))
    return torch.sigmoid(cfg.los_b * (elevation_deg - cfg.los_a) - math.log(cfg.los_a))


def large_scale_gain(horizontal_dist: Tensor, los: Tensor, cfg: UAVEnvConfig) -> Tensor:
    """Large-scale gain ``g`` (linear), ``eq:large_scale_channel-gain``: ``beta0 d^-varsigma``,
    times ``kappa`` when ``los`` is False."""
    dist_sq = horizontal_dist.square() + cfg.altitude**2
    gain = db_to_linear(cfg.ref_gain_db) * dist_sq.pow(-0.5 * cfg.path_loss_exponent)
    return torch.where(los, gain, cfg.nlos_attenuation * gain)


def snr(gain: Tensor, fading: Tensor, tx_power: float, cfg: UAVEnvConfig) -> Tensor:
    """Linear SNR ``P |h|^2 / sigma^2`` with ``|h|^2 = g |h~|^2``, ``eq:SNR``."""
    return tx_power * gain * fading / dbm_to_watt(cfg.noise_dbm)


def transmission_rate(gain: Tensor, fading: Tensor, cfg: UAVEnvConfig) -> Tensor:
    """UAV-to-DC rate ``R_u`` (bit/s), ``eq:Trans_rate``."""
    return cfg.bandwidth * torch.log2(1.0 + snr(gain, fading, cfg.tx_power, cfg))


def solar_energy(altitude: float, cfg: UAVEnvConfig) -> float:
    """Solar energy ``e_r`` (J) reaching the UAV in one slot at ``altitude`` (m), ``eq:-5-1``.

    23.76 J a slot at ``H`` = 100 m with the Table I defaults.
    """
    transmittance = cfg.atm_max_transmittance - cfg.atm_extinction * math.exp(
        -altitude / cfg.scale_height
    )
    return (
        cfg.slot_duration
        * cfg.solar_efficiency
        * cfg.panel_area
        * cfg.solar_irradiance
        * transmittance
    )


def success_probability(
    horizontal_dist: Tensor, snr_threshold: Tensor | float, tx_power: float, cfg: UAVEnvConfig
) -> Tensor:
    """Closed form of ``P(SNR >= threshold)`` under LoS/NLoS mixing and Rayleigh fading.

    With ``|h~|^2 ~ Exp(1)``, ``P(P g X / sigma^2 >= th) = exp(-th sigma^2 / (P g))``, averaged over
    the LoS draw. Used by tests and docs to check the sampled channel.
    """
    p_los = los_probability(horizontal_dist, cfg)
    ones = torch.ones_like(p_los, dtype=torch.bool)
    mean_snr_los = snr(large_scale_gain(horizontal_dist, ones, cfg), 1.0, tx_power, cfg)
    mean_snr_nlos = mean_snr_los * cfg.nlos_attenuation
    return p_los * torch.exp(-snr_threshold / mean_snr_los) + (1 - p_los) * torch.exp(
        -snr_threshold / mean_snr_nlos
    )
