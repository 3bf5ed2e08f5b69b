"""A plain single-environment numpy version of the UAV slot (SPEC 1.3 and 1.4).

This is the "what a researcher would write" baseline of ``python -m uav_torchrl.bench env``: one
environment, numpy arrays for the per-sensor state, Python floats for the UAV. It is written
independently of the torch env on purpose, so a test can cross-check the two on scripted slots.
"""

from __future__ import annotations

import math

import numpy as np

from uav_torchrl.envs.config import UAVEnvConfig


class NumpyUAVEnv:
    """One UAV environment on the config's default task (``sensors`` ``[N, 2]``, no padding)."""

    def __init__(self, cfg: UAVEnvConfig, sensors: np.ndarray, seed: int = 0) -> None:
        self.cfg, self.sensors = cfg, np.asarray(sensors, dtype=np.float64)
        self.rng = np.random.default_rng(seed)
        self.p0 = 1.0 - math.exp(-cfg.sample_rate)
        self.noise = 10 ** ((cfg.noise_dbm - 30) / 10)
        self.beta0 = 10 ** (cfg.ref_gain_db / 10)
        self.xi = 10 ** (cfg.snr_threshold_db / 10)
        h = cfg.altitude
        solar = cfg.slot_duration * cfg.solar_efficiency * cfg.panel_area * cfg.solar_irradiance
        self.solar_air = solar * (
            cfg.atm_max_transmittance - cfg.atm_extinction * math.exp(-h / cfg.scale_height)
        )
        self.solar_ground = solar * (cfg.atm_max_transmittance - cfg.atm_extinction)
        self.reset()

    def reset(self) -> np.ndarray:
        cfg, n = self.cfg, len(self.sensors)
        self.pos = np.array(cfg.dc_position, dtype=np.float64)
        self.v, self.phi, self.energy, self.mode, self.t = 0.0, 0.0, cfg.e_init, 1, 0
        self.sn_has, self.uav_has = np.zeros(n, bool), np.zeros(n, bool)
        self.Y, self.U = np.zeros(n), np.zeros(n)
        self.aoi = np.full(n, cfg.initial_aoi)
        return self.observation()

    def power(self, v: float, a: float) -> float:
        c = self.cfg
        rho, area = c.air_density, c.disc_area
        thrust = (
            math.sqrt(
                (c.mass * a + 0.5 * rho * v * v * c.fuselage_area) ** 2 + (c.mass * c.gravity) ** 2
            )
            / c.rotors
        )
        profile = (
            c.blade_drag
            / 8
            * (thrust / (c.thrust_coef * rho * area) + 3 * v * v)
            * math.sqrt(thrust * rho * c.solidity**2 * area / c.thrust_coef)
        )
        parasite = 0.5 * c.fuselage_drag_ratio * rho * c.solidity * area * v**3
        induced = (
            (1 + c.induced_power_factor)
            * thrust
            * math.sqrt(math.sqrt(thrust**2 / (4 * rho**2 * area**2) + v**4 / 4) - v * v / 2)
        )
        return c.rotors * (profile + parasite + induced)

    def channel_gain(self, node: np.ndarray) -> float:
        c = self.cfg
        r = float(np.hypot(*(self.pos - node)))
        d = math.sqrt(r * r + c.altitude**2)
        theta = math.degrees(math.asin(c.altitude / d))
        p_los = 1 / (1 + c.los_a * math.exp(-c.los_b * (theta - c.los_a)))
        g = self.beta0 * d ** (-c.path_loss_exponent)
        g = g if self.rng.random() < p_los else c.nlos_attenuation * g
        return g * self.rng.exponential()

    def step(self, move: np.ndarray, schedule: int, offload: int) -> tuple[np.ndarray, float, bool]:
        c = self.cfg
        if not 0 <= schedule <= len(self.sensors) or offload not in (0, 1):
            raise ValueError("action out of range")
        arrive = self.rng.random(len(self.sensors)) < self.p0
        self.Y[self.sn_has] += 1
        self.U[self.uav_has] += 1
        self.Y[arrive], self.sn_has[arrive] = 0, True
        e_c = 0.0
        if self.mode == 1:
            n = schedule - 1
            heard = schedule > 0 and self.sn_has[n]
            if (
                heard
                and c.sensor_tx_power * self.channel_gain(self.sensors[n]) / self.noise >= self.xi
            ):
                self.U[n], self.uav_has[n], self.sn_has[n] = self.Y[n] + 1, True, False
            tau = c.slot_duration - c.schedule_duration if schedule > 0 else c.slot_duration
            delivered = False
            if offload == 1:
                rate = c.bandwidth * math.log2(
                    1 + c.tx_power * self.channel_gain(np.array(c.dc_position)) / self.noise
                )
                delivered = c.packet_bits * self.uav_has.sum() <= rate * tau
                e_c += tau * c.tx_power
            if delivered:
                self.aoi[self.uav_has] = self.U[self.uav_has]
                self.aoi[~self.uav_has] += 1
                self.uav_has[:], self.U[:] = False, 0
            else:
                self.aoi += 1
            v1 = min(max(float(move[0]), 0.0), c.max_speed)
            self.phi = (self.phi + min(max(float(move[1]), -c.max_turn), c.max_turn)) % (
                2 * math.pi
            )
            e_c += c.slot_duration * self.power(self.v, (v1 - self.v) / c.slot_duration)
            step = (self.v + v1) / 2 * c.slot_duration
            self.pos = np.clip(
                self.pos + step * np.array([math.cos(self.phi), math.sin(self.phi)]), 0, c.area_size
            )
            self.v = v1
            harvest = self.solar_air if self.rng.random() < c.solar_prob else 0.0
            self.energy = min(self.energy + harvest - e_c, c.battery_capacity)
            if self.energy < c.energy_low:
                self.mode, self.v = 0, 0.0
        else:
            self.aoi += 1
            harvest = self.solar_ground if self.rng.random() < c.solar_prob else 0.0
            self.energy = min(self.energy + harvest, c.battery_capacity)
            if self.energy >= c.energy_resume:
                self.mode = 1
        self.t += 1
        self.e_c = e_c
        reward = -(c.aoi_weight * self.aoi.sum() + c.energy_weight * e_c) / c.horizon
        return self.observation(), reward, self.t >= c.horizon

    def observation(self) -> np.ndarray:
        c = self.cfg
        nodes = np.vstack([np.array(c.dc_position), self.sensors])
        rel = ((self.pos - nodes) / c.area_size).T.ravel()
        t = c.horizon
        return np.concatenate(
            [
                rel,
                [self.v / c.max_speed, math.cos(self.phi), math.sin(self.phi)],
                self.Y / t,
                self.sn_has,
                self.U / t,
                self.uav_has,
                self.aoi / t,
                [self.energy / c.battery_capacity, self.mode, self.t / t],
            ]
        ).astype(np.float32)
