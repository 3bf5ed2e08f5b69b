"""The TorchRL failures that ``uav_torchrl/objectives/compat.py`` works around still happen on
the pinned version: docs/torchrl_compat.md's reproductions run verbatim, each in a fresh
process without ``uav_torchrl`` (whose import registers the composite's KL). A reproduction
that stops failing means TorchRL fixed it: remove that workaround. And with the workarounds,
each loss runs on the same composite actor."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torchrl.objectives import A2CLoss, ClipPPOLoss, KLPENPPOLoss, ValueEstimators

from uav_torchrl.objectives.compat import with_workarounds

DOC = Path(__file__).resolve().parents[2] / "docs" / "torchrl_compat.md"
FENCE = re.compile(r"^```python (file|repro)=(\S+)\n(.*?)^```$", re.M | re.S)
BLOCKS = {(tag, name): body for tag, name, body in FENCE.findall(DOC.read_text())}
REPROS = {name: body for (tag, name), body in BLOCKS.items() if tag == "repro"}
FAILS = re.compile(r"^# fails on torchrl 0\.14\.1: (.+)$", re.M)


@pytest.fixture(scope="module")
def setup_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("compat")
    (root / "composite.py").write_text(BLOCKS[("file", "composite.py")])
    return root


def test_the_doc_reproduces_each_workaround():
    assert set(REPROS) == {"a2c_in_keys", "a2c_entropy", "klpen_kl", "ppo_one_head", "klpen_beta"}


@pytest.mark.parametrize("name", sorted(REPROS))
def test_the_upstream_failure_still_reproduces_on_the_pinned_torchrl(setup_dir, name):
    (expected,) = FAILS.findall(REPROS[name])
    (setup_dir / f"{name}.py").write_text(REPROS[name])
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, f"{name}.py"], cwd=setup_dir, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode != 0, (
        f"{name} no longer fails on this torchrl: its workaround in "
        "uav_torchrl/objectives/compat.py is no longer needed (remove it and its section of "
        "docs/torchrl_compat.md)"
    )
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(expected), done.stderr[-2000:]


@pytest.mark.parametrize("loss_class", [A2CLoss, KLPENPPOLoss, ClipPPOLoss])
def test_with_the_workarounds_each_loss_steps_the_composite_actor(setup_dir, monkeypatch,
                                                                  loss_class):  # fmt: skip
    monkeypatch.syspath_prepend(str(setup_dir))
    from composite import actor, batch, critic
    from torchrl.modules import MaskedCategorical, TanhNormal

    policy = actor(move=TanhNormal, pick=MaskedCategorical)
    loss = with_workarounds(loss_class(policy, critic))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    out = loss(batch(policy))
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    grads = [p.grad for p in policy.parameters()]
    assert all(g is not None and torch.isfinite(g).all() and g.abs().sum() > 0 for g in grads)
    assert isinstance(loss, loss_class)


def test_klpen_beta_is_left_by_forward_and_adapted_by_the_rule(setup_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(setup_dir))
    from composite import actor, batch, critic

    policy = actor()
    loss = with_workarounds(KLPENPPOLoss(policy, critic, dtarg=0.01))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    data = batch(policy)
    for _ in range(200):  # the repro's 160 calls at KL 0 took beta to 0
        out = loss(data)
    assert float(loss.beta) == 1.0 and float(out["beta"]) == 1.0
    for kl, factor in [(0.0, 0.5), (1.0, 2.0), (0.01, 1.0), (0.016, 2.0), (0.006, 0.5)]:
        before = float(loss.beta)
        loss.update_adaptive_parameters({"kl": kl})
        assert float(loss.beta) == before * factor, kl


def test_the_rule_adapts_beta_once_an_iteration_from_the_last_epochs_kl(setup_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(setup_dir))
    from composite import actor, batch, critic

    from uav_torchrl.agents.update import LossUpdate

    seen = []
    policy = actor()
    rule = LossUpdate(KLPENPPOLoss, policy, critic, gamma=0.99, lmbda=0.95, epochs=3,
                      minibatch_size=4)  # fmt: skip
    adapt = rule.loss.update_adaptive_parameters
    monkeypatch.setattr(rule.loss, "update_adaptive_parameters",
                        lambda last: seen.append(last) or adapt(last))  # fmt: skip
    metrics = rule(batch(policy))
    (last,) = seen  # once for 3 epochs of 2 minibatches
    assert last["kl"] > 0.0 and metrics["loss/beta"] == 1.0
    assert float(rule.loss.beta) in {0.5, 1.0, 2.0}
