"""Benchmarks behind ``make bench`` (``python -m uav_torchrl.bench env``)."""
