"""One episode drawn: ``python -m uav_torchrl.plot_episode [policy=greedy | checkpoint=RUN]``.

Three panels: the UAV's path over the sensor map (the DC, the sensors, a line to the scheduled
SN in every slot that schedules one, a star where an offload delivered packets), its energy
with the restoring slots shaded and its speed, and every sensor's AoI at the DC over time
with the mean. The policy acts deterministically unless ``eval.deterministic=false``. Writes
``out`` (PNG) and a PDF beside it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uav_torchrl.cli import entry_point, one_line_hydra_errors
from uav_torchrl.envs import keys as K
from uav_torchrl.evaluate import build_policy, run_policy_job
from uav_torchrl.plots import plt

one_line_hydra_errors()  # Hydra's own errors (an unknown key, ...) as one line, exit 2

log = logging.getLogger("uav_torchrl.plot_episode")


def episode_events(td: TensorDictBase) -> dict[str, torch.Tensor]:
    """From one env's rollout ``[T]``: ``path`` ``[T + 1, 2]`` (start position first),
    ``schedule`` and ``offload`` ``[T]``, ``delivered`` ``[T, N]`` (the SN's AoI at the DC
    fell in that slot: one of its packets was delivered), ``aoi`` ``[T, N]``, ``energy``,
    ``speed`` ``[T]``, ``restoring`` ``[T]`` (bool), ``sensors`` ``[N, 2]`` (existing ones)."""
    nxt = td.get("next")
    mask = td.get(K.SENSOR_MASK)[0]
    aoi_before, aoi = td.get(K.AOI)[:, mask], nxt.get(K.AOI)[:, mask]
    return {
        "path": torch.cat([td.get(K.POSITION)[:1], nxt.get(K.POSITION)]),
        "schedule": td.get(K.SCHEDULE),
        "offload": td.get(K.OFFLOAD),
        "delivered": aoi < aoi_before + 1,
        "aoi": aoi,
        "energy": nxt.get(K.ENERGY).squeeze(-1),
        "speed": nxt.get(K.SPEED).squeeze(-1),
        "restoring": nxt.get(K.INFO_RESTORING).squeeze(-1),
        "sensors": td.get(K.SENSORS)[0, mask],
    }


def draw(events: dict[str, torch.Tensor], dc: tuple[float, float], area: float, title: str,
         out: Path) -> Path:  # fmt: skip
    """The three panels of :func:`episode_events`' output; writes ``out`` and its ``.pdf``."""
    fig = plt.figure(figsize=(13, 4.5))
    grid = fig.add_gridspec(2, 2, width_ratios=[1, 1.4])
    ax_map = fig.add_subplot(grid[:, 0])
    ax_energy, ax_aoi = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
    path, sensors = events["path"].numpy(), events["sensors"].numpy()
    for t in torch.nonzero(events["schedule"] > 0).flatten().tolist():
        b = int(events["schedule"][t]) - 1
        if b < len(sensors):
            ax_map.plot([path[t, 0], sensors[b, 0]], [path[t, 1], sensors[b, 1]], color="C2",
                        lw=0.5, alpha=0.4)  # fmt: skip
    ax_map.plot(path[:, 0], path[:, 1], color="C0", lw=1.2, label="UAV path")
    ax_map.scatter(sensors[:, 0], sensors[:, 1], color="C1", s=25, label="sensors", zorder=3)
    for n, (x, y) in enumerate(sensors, start=1):
        ax_map.annotate(str(n), (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax_map.scatter(*dc, marker="s", color="k", s=50, label="data center", zorder=3)
    slots = torch.nonzero(events["delivered"].any(-1) & (events["offload"] == 1)).flatten()
    ax_map.scatter(path[slots, 0], path[slots, 1], marker="*", color="C3", s=60, zorder=4,
                   label=f"offloads that delivered ({len(slots)})")  # fmt: skip
    ax_map.plot([], [], color="C2", lw=0.5, label="scheduled SN")
    ax_map.set(xlim=(0, area), ylim=(0, area), aspect="equal", title=title, xlabel="x (m)",
               ylabel="y (m)")  # fmt: skip
    ax_map.legend(fontsize=6, loc="lower right")
    t = torch.arange(1, len(events["energy"]) + 1).numpy()
    ax_energy.plot(t, events["energy"].numpy(), color="C0", label="battery (J)")
    for s in torch.nonzero(events["restoring"]).flatten().tolist():
        ax_energy.axvspan(s + 0.5, s + 1.5, color="C7", alpha=0.3, lw=0)
    ax_energy.set_ylabel("battery (J); grey: restoring")
    speed = ax_energy.twinx()
    speed.plot(t, events["speed"].numpy(), color="C1", lw=0.8)
    speed.set_ylabel("speed (m/s)", color="C1")
    ax_aoi.plot(t, events["aoi"].numpy(), lw=0.5, alpha=0.6)
    ax_aoi.plot(t, events["aoi"].mean(-1).numpy(), color="k", lw=2, label="mean over SNs")
    ax_aoi.set(xlabel="slot", ylabel="AoI at the DC (slots)")
    ax_aoi.legend(fontsize=7)
    for ax in (ax_map, ax_energy, ax_aoi):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    fig.savefig(out.with_suffix(".pdf"))
    plt.close(fig)
    return out


def run(cfg: DictConfig, policy_name: str, output_dir: Path, env_overrides: list[str]) -> Path:
    """Plays one episode of ``cfg``'s policy or checkpoint and draws it; returns the PNG."""
    torch.manual_seed(cfg.seed)
    env, policy, trained = build_policy(cfg, env_overrides)
    exploration = (
        ExplorationType.DETERMINISTIC if cfg.eval.deterministic else ExplorationType.RANDOM
    )
    with torch.no_grad(), set_exploration_type(exploration):
        td = env.rollout(env.max_episode_steps, policy, break_when_any_done=False)[0]
    events = episode_events(td)
    c = env.config
    cost = -float(td.get(("next", K.REWARD)).sum())
    title = f"{trained or policy_name}: cost {cost:.1f}, N = {len(events['sensors'])}"
    out = draw(events, tuple(c.dc_position), c.area_size, title,
               Path(cfg.out) if cfg.out else output_dir / "episode.png")  # fmt: skip
    log.info("%s; wrote %s and %s", title, out, out.with_suffix(".pdf"))
    return out


@hydra.main(config_path="conf", config_name="plot_episode", version_base="1.3")
@entry_point
def main(cfg: DictConfig) -> None:
    run_policy_job(run, cfg)


if __name__ == "__main__":
    main()
