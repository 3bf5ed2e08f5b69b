"""The fused CPU slot (``UAVDataCollectionEnv(kernel="cpp")``): ``slot_kernel.cpp``, built on
first use with ``torch.utils.cpp_extension`` (about a minute, with a log line saying so).

The build lives in torch's extension cache (``TORCH_EXTENSIONS_DIR``, by default
``~/.cache/torch_extensions``) in a folder named by a hash of the source, the build flags and
the Python and torch versions (:func:`build_dir`), which holds its own copy of the source: every
checkout of the same source shares one build, and another version of the source gets its own
instead of rebuilding over it.

:func:`step` has the signature and results of :func:`uav_torchrl.envs.dynamics.step`, the
reference it is tested against; it runs the whole slot as one loop over the batch (threads from
torch's intra-op pool), writing every output once.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import sys
from pathlib import Path
from types import ModuleType

import torch
from torch import Tensor

from uav_torchrl.envs import physics
from uav_torchrl.envs.dynamics import State

_SOURCE = Path(__file__).with_name("slot_kernel.cpp")
# OpenMP gives at::parallel_for its threads; no errno lets sqrt be one instruction
_CFLAGS = ("-O3", "-fopenmp", "-fno-math-errno")
_LDFLAGS = ("-fopenmp",)
log = logging.getLogger(__name__)

# The constants in the order of the kernel's ``Const`` enum, after the two link powers (sensor,
# UAV): names of :func:`dynamics.constants`, then of :class:`physics.Physics` attributes.
_CONSTANTS = (
    "uplink_threshold", "tx_scheduled", "tx_alone", "tx_power", "packet_bits", "solar_air",
    "solar_ground", "energy_low", "energy_resume", "battery", "area", "max_speed", "max_turn",
    "two_pi", "half_slot", "inv_slot", "slot", "aoi_weight", "energy_weight", "reward_scale",
    "inv_horizon", "inv_speed", "inv_capacity",
)  # fmt: skip
_PHYSICS = (
    "_mass", "_body_drag", "_weight_sq", "_per_rotor", "_profile_thrust", "_profile",
    "_parasite", "_induced_thrust", "_induced", "_rotors", "_altitude", "_altitude_sq",
    "_los_scale", "_los_shift", "_gain_exponent", "_ref_gain", "_nlos_gain", "_inv_noise",
    "_bandwidth",
)  # fmt: skip

_STATE_KEYS = (
    "position", "speed", "heading", "direction", "energy", "mode", "t", "sn_has", "sn_age",
    "uav_has", "uav_age", "aoi", "e_c", "restoring",
)  # fmt: skip


def build_dir(source: Path = _SOURCE) -> tuple[Path, str]:
    """The folder the extension of ``source`` is built in and the extension's name, both keyed
    by a hash of the source's text, the build flags and the Python and torch versions."""
    from torch.utils import cpp_extension

    key = repr((_CFLAGS, _LDFLAGS, sys.version_info[:2], torch.__version__)).encode()
    digest = hashlib.sha256(source.read_bytes() + key).hexdigest()[:16]
    name = f"uav_torchrl_slot_kernel_{digest}"
    root = os.environ.get("TORCH_EXTENSIONS_DIR") or cpp_extension.get_default_build_root()
    return Path(root) / name, name


@functools.cache
def load(source: Path = _SOURCE) -> ModuleType:
    """Builds (the first time for this version of ``source``) and imports the extension."""
    import ninja  # the pinned build tool; its directory need not be on PATH (e.g. no venv)
    from torch.utils import cpp_extension

    if ninja.BIN_DIR not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = ninja.BIN_DIR + os.pathsep + os.environ.get("PATH", "")
    folder, name = build_dir(source)
    copy = folder / source.name  # the same path for every checkout: ninja sees one build
    if not copy.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f"{source.name}.{os.getpid()}.tmp"
        tmp.write_bytes(source.read_bytes())
        os.replace(tmp, copy)
    if not (folder / f"{name}.so").is_file():
        log.warning("building the fused C++ slot kernel in %s (about a minute, once for this "
                    "version of %s)", folder, source.name)  # fmt: skip
    return cpp_extension.load(
        name=name, sources=[str(copy)], build_directory=str(folder),
        extra_cflags=list(_CFLAGS), extra_ldflags=list(_LDFLAGS), verbose=False,
    )  # fmt: skip


def constants(c: dict[str, Tensor], phy: physics.Physics) -> Tensor:
    """The kernel's constants vector, float32 ``[K]`` on the CPU."""
    values = [*c["link_power"], *(c[n] for n in _CONSTANTS), *(getattr(phy, n) for n in _PHYSICS)]
    return torch.stack(values).to(torch.float32).cpu().contiguous()


def step(
    consts: Tensor, task: dict[str, Tensor], s: State, move: Tensor, schedule: Tensor,
    offload: Tensor, arrivals: Tensor, uniforms: Tensor,
) -> tuple[State, Tensor, Tensor]:  # fmt: skip
    """The next state, the reward ``[B, 1]`` and the observation (see ``dynamics.step``);
    ``consts`` is :func:`constants`; the discrete actions must be in range (the env checks)."""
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
