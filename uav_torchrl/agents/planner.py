"""The planning reference (``policy=planner``): a simulation-based lookahead on the env's own state.

At every slot the planner copies the evaluated env's state (:meth:`UAVDataCollectionEnv.get_state`)
into ``C x S`` rows of one batched lookahead env per evaluated env: ``C`` candidate first actions
(fly toward one of the ``targets`` SNs the AoI heuristic ranks first, at each of ``speeds``,
scheduling one of the ``uploads`` SNs of highest expected gain), each followed by the base policy
(the tuned AoI heuristic) for the rest of the ``horizon``, over ``S`` sampled futures. It plays
the candidate with the lowest mean cost over the horizon. This is Bertsekas' rollout algorithm:
the base policy's own first action is among the candidates, so with enough samples the planner is
no worse than its base policy.

The ``S`` futures of one evaluated env are common to its ``C`` candidates (the same arrivals,
channel and harvest draws: common random numbers), so candidates are compared on the same luck,
and every draw comes from the planner's own generator (seed ``seed + LOOKAHEAD_SEED_OFFSET``):
the evaluated episode's generator is never read or advanced.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from uav_torchrl.agents.heuristics import (
    GREEDY_IN_KEYS,
    GreedyAoI,
    UplinkGain,
    greedy_policy,
    steer,
    target_scores,
)
from uav_torchrl.envs import keys as K
from uav_torchrl.envs.uav_env import UAVDataCollectionEnv
from uav_torchrl.errors import ConfigError, check_choice, check_number, config_scope

# The lookahead's seeds lie in [LOOKAHEAD_SEED_OFFSET, 2**32), above every training, evaluation,
# tuning and adaptation seed of a run (docs/model.md, "Random streams"); the CPU generator keeps
# a seed's low 32 bits, so a planner seed must stay below MAX_PLANNER_SEED. Evaluation planners
# (policy=planner) take seeds below TEACHER_SEED_OFFSET, a warm start's teacher the run's seed
# plus it, so an evaluation's lookahead never draws a teacher's numbers.
LOOKAHEAD_SEED_OFFSET = 4_100_000_000
MAX_PLANNER_SEED = 2**32 - LOOKAHEAD_SEED_OFFSET
TEACHER_SEED_OFFSET = 100_000_000


class LookaheadEnv(UAVDataCollectionEnv):
    """``rows x candidates x samples`` copies whose random draws are shared by the candidates of
    a row and a sample (common random numbers); otherwise the UAV env."""

    def __init__(self, config, rows: int, candidates: int, samples: int, seed: int,
                 device: torch.device | str, kernel: str) -> None:  # fmt: skip
        self._layout = (rows, candidates, samples)
        super().__init__(config, batch_size=[rows * candidates * samples], seed=seed,
                         device=device, kernel=kernel)  # fmt: skip
        self._shared_bits = torch.empty(rows, 1, samples, self._bits.shape[-1],
                                        dtype=torch.int64, device=self.device)  # fmt: skip

    def _words(self) -> Tensor:
        rows, candidates, samples = self._layout
        bits = self._shared_bits.random_(-(2**63), 2**63 - 1, generator=self._generator)
        return bits.expand(rows, candidates, samples, -1).reshape(self.num_envs, -1)


class LookaheadPlanner(TensorDictModuleBase):
    """The rollout planner of one evaluated UAV env (see the module docstring).

    Args:
        env: the evaluated env (a :class:`UAVDataCollectionEnv`, or an env wrapping one); the
            planner reads its state at every call, so it acts for that env only.
        horizon: slots simulated per decision (the first one included), cut at the episode's end.
        samples: sampled futures per candidate.
        targets: candidate targets, the SNs the AoI heuristic ranks first (:func:`target_scores`,
            then the AoI of SNs without a packet).
        uploads: candidate schedules, the SNs whose upload gains the most AoI in expectation
            (:class:`UplinkGain`; with ``schedule="target"`` the heuristic's own first); none
            when no SN holds a packet.
        speeds: candidate cruising speeds (m/s), each in ``(0, max_speed]``.
        base_speed, schedule: the base policy, the cruising AoI heuristic at ``base_speed`` with
            ``schedule`` (:class:`GreedyAoI`); the candidates schedule by the same rule.
        seed: the lookahead's stream is ``seed + LOOKAHEAD_SEED_OFFSET``.
    """

    def __init__(self, env, horizon: int = 10, samples: int = 4, targets: int = 3,
                 uploads: int = 1, speeds: Sequence[float] = (8.0, 10.0, 12.0),
                 base_speed: float = 10.0, schedule: str = "gain",
                 seed: int = 0) -> None:  # fmt: skip
        super().__init__()
        self.env = env.base_env if hasattr(env, "base_env") else env
        if not isinstance(self.env, UAVDataCollectionEnv):
            raise ValueError(f"policy=planner plans on the UAV env (env=uav), not {type(env)}")
        cfg = self.env.config
        check_number("horizon", horizon, 1, cfg.horizon, integer=True)
        check_number("samples", samples, 1, integer=True)
        check_number("targets", targets, 1, cfg.n_max, integer=True)
        check_number("seed", seed, 0, MAX_PLANNER_SEED - 1, integer=True)
        check_choice("schedule", schedule, ("target", "gain"))
        if not isinstance(speeds, Sequence) or isinstance(speeds, str) or len(speeds) == 0:
            raise ConfigError("speeds", speeds, f"a non-empty list of speeds in (0, "
                              f"{cfg.max_speed:g}] m/s", "is not a list")  # fmt: skip
        for v in speeds:
            check_number("speeds", v, 0.0, cfg.max_speed, low_open=True)
        check_number("uploads", uploads, 1, cfg.n_max, integer=True)
        self.horizon, self.samples, self.targets, self.uploads = horizon, samples, targets, uploads
        self.speeds = torch.tensor([float(v) for v in speeds])  # a Hydra ListConfig too
        self.seed = seed + LOOKAHEAD_SEED_OFFSET
        self.rule = GreedyAoI(cfg, base_speed, cruise=True, schedule=schedule)
        self.gain = UplinkGain(cfg)
        self.in_keys = [*GREEDY_IN_KEYS, K.T]
        self.out_keys = [K.MOVE, K.SCHEDULE, K.OFFLOAD]
        self._sim: LookaheadEnv | None = None

    @property
    def candidates(self) -> int:
        """``C``: candidate first actions per decision."""
        return self.targets * len(self.speeds) * self.uploads

    def _lookahead_env(self) -> LookaheadEnv:
        if self._sim is None:  # built once: its generator is the planner's stream
            env = self.env
            sim = LookaheadEnv(env.config, env.num_envs, self.candidates, self.samples,
                               self.seed, env.device, env.kernel)  # fmt: skip
            self._sim, self._base = sim, greedy_policy(sim, self.rule.speed, cruise=True,
                                                       schedule=self.rule.schedule)  # fmt: skip
        return self._sim

    def _candidate_actions(self, td: TensorDictBase) -> tuple[Tensor, Tensor, Tensor]:
        """``[B, C, 2]`` moves, ``[B, C]`` schedules and offloads, ordered (target, speed,
        upload)."""
        s = {k[-1]: td.get(k) for k in self.in_keys}
        cfg, b = self.env.config, td.shape[0]
        gains = self.gain(s["position"], s["aoi"], s["sn_age"], s["sn_has_packet"], s["uav_age"],
                          s["uav_has_packet"], s["sensors"], s["sensor_mask"],
                          self.rule.dc.to(td.device))  # fmt: skip
        if self.rule.schedule == "target":  # the heuristic's own upload first
            first = target_scores(s["aoi"], s["sn_has_packet"], s["sensor_mask"]).argmax(-1)
            gains = gains.scatter(-1, first[:, None], torch.inf)
        best = gains.topk(self.uploads, dim=-1)
        schedule = torch.where(torch.isfinite(best.values), best.indices + 1, 0)  # [B, U]
        offload = (s["uav_has_packet"].any(-1, keepdim=True) | (schedule > 0)).long()
        # rank the SNs as the heuristic does, SNs without a packet by their AoI after those with
        scores = target_scores(s["aoi"], s["sn_has_packet"], s["sensor_mask"])
        fallback = torch.where(s["sensor_mask"], s["aoi"] - 1e9, -torch.inf)
        ranked = torch.where(torch.isfinite(scores), scores, fallback)
        top = ranked.topk(self.targets, dim=-1).indices  # [B, M]; top 1 is the heuristic's target
        goals = torch.gather(s["sensors"], 1, top[..., None].expand(b, self.targets, 2))
        speeds = self.speeds.to(td.device)
        m, v = self.targets, len(speeds)
        goals = goals[:, :, None].expand(b, m, v, 2)
        moves = steer(cfg, s["position"][:, None, None], s["speed"][:, None, None],
                      s["heading"][:, None, None], goals, speeds[None, None, :, None].expand(
                          b, m, v, 1), cruise=True)  # fmt: skip
        c, u = self.candidates, self.uploads
        moves = moves.reshape(b, m * v, 1, 2).expand(b, m * v, u, 2).reshape(b, c, 2)
        schedule = schedule[:, None].expand(b, m * v, u).reshape(b, c)
        return moves, schedule, offload[:, None].expand(b, m * v, u).reshape(b, c)

    @torch.no_grad()
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        sim, base = self._lookahead_env(), self._base
        b, c, s = self.env.num_envs, self.candidates, self.samples
        if td.shape != torch.Size([b]):
            raise ValueError(f"the planner acts for its env's batch [{b}], got {list(td.shape)}")
        sim.set_state({k: v.repeat_interleave(c * s, 0) for k, v in self.env.get_state().items()})
        moves, schedules, offloads = self._candidate_actions(td)

        def rows(x: Tensor) -> Tensor:  # [B, C, ...] -> [B C S, ...]
            return x[:, :, None].expand(b, c, s, *x.shape[2:]).reshape(b * c * s, *x.shape[2:])

        step = TensorDict({K.ACTION: {"move": rows(moves), "schedule": rows(schedules),
                                      "offload": rows(offloads)}}, batch_size=[b * c * s],
                          device=sim.device)  # fmt: skip
        t0 = td.get(K.T).reshape(b)
        cost = torch.zeros(b * c * s, device=sim.device)
        horizon = self.env.config.horizon
        for k in range(min(self.horizon, horizon - int(t0.min()))):
            out = sim.step(step).get("next")
            alive = (rows(t0[:, None]) + k) < horizon  # slots past the episode's end count 0
            cost -= out.get(K.REWARD).reshape(-1) * alive
            step = base(out)
        best = cost.view(b, c, s).mean(-1).argmin(-1)
        pick = torch.arange(b, device=td.device)
        td.set(K.MOVE, moves[pick, best])
        td.set(K.SCHEDULE, schedules[pick, best])
        td.set(K.OFFLOAD, offloads[pick, best])
        return td


def planner_policy(env, horizon: int = 10, samples: int = 4, targets: int = 3,
                   uploads: int = 1, speeds: Sequence[float] = (8.0, 10.0, 12.0),
                   base_speed: float = 10.0, schedule: str = "gain",
                   seed: int = 0) -> LookaheadPlanner:  # fmt: skip
    """The planning reference of ``env`` (``policy=planner``; :class:`LookaheadPlanner`); its
    ``seed`` is below ``TEACHER_SEED_OFFSET``."""
    with config_scope("policy"):
        check_number("seed", seed, 0, TEACHER_SEED_OFFSET - 1, integer=True)
        return LookaheadPlanner(env, horizon, samples, targets, uploads, speeds, base_speed,
                                schedule, seed)  # fmt: skip
