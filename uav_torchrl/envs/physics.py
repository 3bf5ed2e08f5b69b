"""Channel, propulsion and solar models of the paper (section II).

:class:`Physics` holds the constants of one :class:`UAVEnvConfig` as 0-dim tensors on a device
(combined where the equations allow), so that its methods, pure functions of their tensor
arguments, cost one kernel per operation in the env's step. Each method works elementwise on any
shape and cites its equation (the paper's ``\\label``); tests check them against closed forms and
the SPEC section 2 sanity figures.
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


def solar_energy(altitude: float, cfg: UAVEnvConfig) -> float:
    """Solar energy ``e_r`` (J) reaching the UAV in one slot at ``altitude`` (m), ``eq:-5-1``.

    23.76 J a slot at ``H`` = 100 m with the Table I defaults.
    """
    transmittance = cfg.atm_max_transmittance - cfg.atm_extinction * math.exp(
        -altitude / cfg.scale_height
    )
    area_power = cfg.solar_efficiency * cfg.panel_area * cfg.solar_irradiance
    return cfg.slot_duration * area_power * transmittance


class Physics:
    """The models of one config, evaluated with constants on ``device``.

    Args:
        cfg: the env config.
        device: where the constants (and so the results) live.
    """

    def __init__(self, cfg: UAVEnvConfig, device: torch.device | str | None = None) -> None:
        def const(value: float) -> Tensor:
            return torch.tensor(value, dtype=torch.float32, device=device)

        rho, area = cfg.air_density, cfg.disc_area
        self.cfg = cfg
        # eq:Thrust_rotor
        self._mass = const(cfg.mass)
        self._body_drag = const(0.5 * rho * cfg.fuselage_area)
        self._weight_sq = const((cfg.mass * cfg.gravity) ** 2)
        self._per_rotor = const(1.0 / cfg.rotors)
        # eq:Energy_Consumption: profile, parasite and induced terms
        self._three = const(3.0)
        self._profile_thrust = const(1.0 / (cfg.thrust_coef * rho * area))
        self._profile = const(
            cfg.blade_drag / 8.0 * math.sqrt(rho * cfg.solidity**2 * area / cfg.thrust_coef)
        )
        self._parasite = const(0.5 * cfg.fuselage_drag_ratio * rho * cfg.solidity * area)
        self._induced_thrust = const(1.0 / (4.0 * rho**2 * area**2))
        self._quarter, self._half = const(0.25), const(0.5)
        self._induced = const(1.0 + cfg.induced_power_factor)
        self._rotors = const(float(cfg.rotors))
        # LoS probability and eq:large_scale_channel-gain
        self._altitude, self._altitude_sq = const(cfg.altitude), const(cfg.altitude**2)
        self._los_scale = const(cfg.los_b * 180.0 / math.pi)
        self._los_shift = const(cfg.los_b * cfg.los_a + math.log(cfg.los_a))
        self._gain_exponent = const(-0.5 * cfg.path_loss_exponent)
        self._ref_gain = const(db_to_linear(cfg.ref_gain_db))
        self._nlos_gain = const(db_to_linear(cfg.ref_gain_db) * cfg.nlos_attenuation)
        self._inv_noise = const(1.0 / dbm_to_watt(cfg.noise_dbm))
        self._one, self._bandwidth = const(1.0), const(cfg.bandwidth)

    def rotor_thrust(self, speed: Tensor, accel: Tensor) -> Tensor:
        """Thrust of each rotor ``T_h`` (N), ``eq:Thrust_rotor``; ``speed`` m/s, ``accel`` m/s^2."""
        drag = torch.addcmul(accel * self._mass, speed.square(), self._body_drag)
        return torch.addcmul(self._weight_sq, drag, drag).sqrt_().mul_(self._per_rotor)

    def propulsion_power(self, speed: Tensor, accel: Tensor) -> Tensor:
        """Propulsion power ``P_c^p`` (W), ``eq:Energy_Consumption``.

        ``speed`` is the start-of-slot speed ``v_s(t)``; ``accel`` is ``a_c = (v(t+1) - v(t)) /
        tau0``. Gives 172.39 W when hovering with the Table I defaults.
        """
        v2 = speed.square()
        thrust = self.rotor_thrust(speed, accel)
        profile = torch.addcmul(v2 * self._three, thrust, self._profile_thrust)
        profile.mul_(thrust.sqrt()).mul_(self._profile)
        parasite = v2 * speed * self._parasite
        induced = torch.addcmul(v2.square() * self._quarter, thrust.square(), self._induced_thrust)
        induced = induced.sqrt_().sub_(v2 * self._half).sqrt_().mul_(thrust).mul_(self._induced)
        return (profile + parasite + induced).mul_(self._rotors)

    def los_probability(self, horizontal_dist: Tensor) -> Tensor:
        """LoS probability ``p^LoS`` with a ground node at horizontal distance ``r`` (m), the
        equation after ``eq:channel_gain``: the elevation ``(180 / pi) arcsin(H / d)`` degrees is
        computed as the equal ``arctan(H / r)`` (``r = 0`` gives 90 degrees)."""
        elevation = torch.atan(self._altitude / horizontal_dist)
        return torch.sigmoid(elevation.mul_(self._los_scale).sub_(self._los_shift))

    def large_scale_gain(self, horizontal_dist: Tensor, los: Tensor) -> Tensor:
        """Large-scale gain ``g`` (linear), ``eq:large_scale_channel-gain``: ``beta0 d^-varsigma``,
        times ``kappa`` where ``los`` is False."""
        dist_sq = torch.addcmul(self._altitude_sq, horizontal_dist, horizontal_dist)
        path = dist_sq.log_().mul_(self._gain_exponent).exp_()
        return path.mul_(torch.where(los, self._ref_gain, self._nlos_gain))

    def snr(self, gain: Tensor, fading: Tensor | float, tx_power: Tensor | float) -> Tensor:
        """Linear SNR ``P g |h~|^2 / sigma^2``, ``eq:SNR`` (``tx_power`` in W)."""
        return gain * fading * tx_power * self._inv_noise

    def rate(self, snr: Tensor) -> Tensor:
        """Shannon rate ``B log2(1 + SNR)`` (bit/s) of the DC link, ``eq:Trans_rate``."""
        return (snr + self._one).log2_().mul_(self._bandwidth)

    def transmission_rate(self, gain: Tensor, fading: Tensor) -> Tensor:
        """UAV-to-DC rate ``R_u`` (bit/s), ``eq:Trans_rate``, at transmit power ``P_t``."""
        return self.rate(self.snr(gain, fading, self.cfg.tx_power))

    def success_probability(
        self, horizontal_dist: Tensor, snr_threshold: float, tx_power: float
    ) -> Tensor:
        """Closed form of ``P(SNR >= threshold)`` over the LoS draw and Rayleigh fading: with
        ``|h~|^2 ~ Exp(1)``, ``P(P g X / sigma^2 >= th) = exp(-th sigma^2 / (P g))``. Tests and
        docs check the sampled channel against it."""
        p_los = self.los_probability(horizontal_dist)
        mean_los = self.snr(
            self.large_scale_gain(horizontal_dist, torch.ones_like(p_los).bool()), 1.0, tx_power
        )
        mean_nlos = mean_los * self.cfg.nlos_attenuation
        return p_los * torch.exp(-snr_threshold / mean_los) + (1 - p_los) * torch.exp(
            -snr_threshold / mean_nlos
        )
