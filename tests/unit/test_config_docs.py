"""docs/config.md documents every config group option and every top-level key of each entry
point's config, as ``uav_torchrl/conf/`` holds them: a new option fails here until it is
documented."""

import re
from pathlib import Path

import pytest
from hydra import initialize_config_dir
from omegaconf import OmegaConf

from tests.conftest import CONF_DIR
from uav_torchrl.cli import HYDRA_GROUPS, group_options

DOC = Path(__file__).resolve().parents[2] / "docs" / "config.md"
PRIMARY = sorted(p.stem for p in CONF_DIR.glob("*.yaml"))  # config, evaluate, meta_test, ...
GROUPS = sorted({str(p.parent.relative_to(CONF_DIR)) for p in CONF_DIR.rglob("*.yaml")
                 if p.parent != CONF_DIR})  # fmt: skip


def sections(text: str) -> list[tuple[str, str]]:
    """``(heading, body)`` of every heading of ``text``, the body running to the next heading."""
    parts = re.split(r"^(#+ .*)$", text, flags=re.M)
    return list(zip(parts[1::2], parts[2::2], strict=True))


def section_of(name: str) -> str:
    """The text of the sections whose heading names ``name`` in backticks."""
    found = [h + b for h, b in sections(DOC.read_text()) if f"`{name}`" in h]
    assert found, f"docs/config.md has no section whose heading names `{name}`"
    return "\n".join(found)


def options(group: str) -> list[str]:
    """A group's options in ``uav_torchrl/conf/``, and for Hydra's groups that a user picks
    (the launchers, the sweepers) every one Hydra can load, the installed plugins' too."""
    if group not in HYDRA_GROUPS:
        return [name for name, _ in group_options(group)]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return [name for name, _ in group_options(group)]


@pytest.mark.parametrize("group", [*GROUPS, *(g for g in HYDRA_GROUPS if g not in GROUPS)])
def test_every_option_of_every_config_group_is_documented(group):
    text = section_of(group)
    missing = [o for o in options(group) if f"`{o}`" not in text and f"`{group}={o}`" not in text]
    assert not missing, f"docs/config.md, section `{group}`, lacks {missing}"


@pytest.mark.parametrize("primary", PRIMARY)
def test_every_top_level_key_of_every_entry_point_is_documented(primary):
    text = section_of(f"conf/{primary}.yaml")
    config = OmegaConf.load(CONF_DIR / f"{primary}.yaml")
    keys = [k for k in config if k not in ("defaults", "hydra")]
    missing = [k for k in keys if not re.search(rf"`{re.escape(str(k))}[`.=]", text)]
    assert not missing, f"docs/config.md, section conf/{primary}.yaml, lacks {missing}"
