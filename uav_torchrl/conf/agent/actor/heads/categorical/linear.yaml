# Logits by a linear layer with small weights; a categorical head is _target_(in_features=width, head=CategoricalHead) -> features -> logits (docs/extending.md).
_target_: uav_torchrl.modules.make_logits
