"""The fused CPU slot (``UAVDataCollectionEnv(kernel="cpp")``): ``slot_kernel.cpp``, built on
first use with ``torch.utils.cpp_extension`` (about a minute; PyTorch caches the build under
``TORCH_EXTENSIONS_DIR``, by default ``~/.cache/torch_extensions``).

:func:`step` has the signature and results of :func:`uav_torchrl.envs.dynamics.step`, the
reference it is tested against; it runs the whole slot as one loop over the batch (threads from
torch's intra-op pool), writing every output once.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from types import ModuleType

import torch
from torch import Tensor

from uav_torchrl.envs import physics
from uav_torchrl.envs.dynamics import State

_SOURCE = Path(__file__).with_name("slot_kernel.cpp")

# The constants in the order of the kernel's ``Const`` enum: (source, name), where source is
# "c" for :func:`dynamics.constants` and "phy" for a :class:`physics.Physics` attribute.
_CONSTANTS = (
    ("link_up", None), ("link_dc", None), ("c", "uplink_threshold"), ("c", "tx_scheduled"),
    ("c", "tx_alone"), ("c", "tx_power"), ("c", "packet_bits"), ("c", "solar_air"),
    ("c", "solar_ground"), ("c", "energy_low"), ("c", "energy_resume"), ("c", "battery"),
    ("c", "area"), ("c", "max_speed"), ("c", "max_turn"), ("c", "two_pi"), ("c", "half_slot"),
    ("c", "inv_slot"), ("c", "slot"), ("c", "aoi_weight"), ("c", "energy_weight"),
    ("c", "reward_scale"), ("c", "inv_horizon"), ("c", "inv_speed"), ("c", "inv_capacity"),
    ("phy", "_mass"), ("phy", "_body_drag"), ("phy", "_weight_sq"), ("phy", "_per_rotor"),
    ("phy", "_profile_thrust"), ("phy", "_profile"), ("phy", "_parasite"),
    ("phy", "_induced_thrust"), ("phy", "_induced"), ("phy", "_rotors"), ("phy", "_altitude"),
    ("phy", "_altitude_sq"), ("phy", "_los_scale"), ("phy", "_los_shift"),
    ("phy", "_gain_exponent"), ("phy", "_ref_gain"), ("phy", "_nlos_gain"), ("phy", "_inv_noise"),
    ("phy", "_bandwidth"),
)  # fmt: skip

_STATE_KEYS = (
    "position", "speed", "heading", "direction", "energy", "mode", "t", "sn_has", "sn_age",
    "uav_has", "uav_age", "aoi", "e_c", "restoring",
)  # fmt: skip


@functools.cache
def load() -> ModuleType:
    """Builds (first time) and imports the extension."""
    import ninja  # the pinned build tool; its directory need not be on PATH (e.g. no venv)
    from torch.utils import cpp_extension

    if ninja.BIN_DIR not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = ninja.BIN_DIR + os.pathsep + os.environ.get("PATH", "")

    return cpp_extension.load(
        name="uav_torchrl_slot_kernel", sources=[str(_SOURCE)],
        # OpenMP gives at::parallel_for its threads; no errno lets sqrt be one instruction
        extra_cflags=["-O3", "-fopenmp", "-fno-math-errno"], extra_ldflags=["-fopenmp"],
        verbose=False,
    )  # fmt: skip


def constants(c: dict[str, Tensor], phy: physics.Physics) -> Tensor:
    """The kernel's constants vector, float32 ``[K]`` on the CPU."""
    values = []
    for source, name in _CONSTANTS:
        if source == "link_up":
            values.append(c["link_power"][0])
        elif source == "link_dc":
            values.append(c["link_power"][1])
        else:
            values.append(c[name] if source == "c" else getattr(phy, name))
    return torch.stack(values).to(torch.float32).cpu().contiguous()


def step(
    consts: Tensor, task: dict[str, Tensor], s: State, move: Tensor, schedule: Tensor,
    offload: Tensor, arrivals: Tensor, uniforms: Tensor,
) -> tuple[State, Tensor, Tensor]:  # fmt: skip
    """The next state, the reward ``[B, 1]`` and the observation (see ``dynamics.step``);
    ``consts`` is :func:`constants`."""
    out = load().slot(
        consts, s["position"], s["speed"], s["heading"], s["energy"], s["mode"], s["t"],
        s["sn_has"], s["sn_age"], s["uav_has"], s["uav_age"], s["aoi"],
        task["arrival_threshold"], task["solar_prob"], task["mask"], task["node_x"],
        task["node_y"], task["node_scale"], task["node_offset"], move.contiguous(),
        schedule.contiguous(), offload.contiguous(), arrivals, uniforms.contiguous(),
    )  # fmt: skip
    state = dict(zip(_STATE_KEYS, out[:14], strict=True))
    state["sn_has_packet"], state["uav_has_packet"] = out[16], out[17]
    return state, out[14], out[15]
