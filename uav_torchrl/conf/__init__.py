"""The Hydra configs of the entry points: a package, so that an installed console script
(module mode) finds them as ``pkg://uav_torchrl.conf``."""
