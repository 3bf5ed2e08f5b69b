"""``python -m uav_torchrl.bench env [--batch-sizes ...] [--kernels ...] [--seconds S]
[--write FILE]``, ``python -m uav_torchrl.bench meta [--json PATH] [--write FILE]`` or
``python -m uav_torchrl.bench train [--settings ...] [--repeats N] [--json PATH] [--write FILE]``.
``python -m uav_torchrl.bench offpolicy [--frames N] [--uav-frames N] [--json PATH]
[--write FILE]``.

``env`` prints a markdown table of env-steps/s, ``meta`` MLCADRL's cost per meta-iteration
(:mod:`uav_torchrl.bench.meta`), ``train`` every part of a CADRL iteration beside its
plain-torch floor and then ``meta`` (:mod:`uav_torchrl.bench.train`), ``offpolicy`` the
off-policy agents' frames/s beside Stable-Baselines3's DQN (:mod:`uav_torchrl.bench.offpolicy`);
``--write`` replaces the section between ``<!-- bench:<what>:start -->`` and
``<!-- bench:<what>:end -->`` of FILE with it, ``--json`` writes the measurements.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
from collections.abc import Callable
from datetime import date
from pathlib import Path

import torch

from uav_torchrl.bench import meta, offpolicy
from uav_torchrl.bench import train as train_bench
from uav_torchrl.bench.env_throughput import run
from uav_torchrl.utils import tune_allocator

START, END = "<!-- bench:env:start -->", "<!-- bench:env:end -->"


def machine() -> str:
    """CPU model, core count and library versions."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return (
        f"{model}, {os.cpu_count()} cores, torch {torch.__version__} "
        f"({torch.get_num_threads()} threads), Python {platform.python_version()}"
    )


def markdown(results: dict, command: str, tuned: bool, target_batch: int = 4096) -> str:
    """The results as the benchmarks.md section."""
    base, rates = results["numpy"], results["rates"]
    kernels = list(rates)
    header = " | ".join(f"`kernel={k}` (vs numpy)" for k in kernels)
    lines = [
        START,
        f"Measured {date.today().isoformat()} on {machine()}, device `{results['device']}`; "
        f"glibc allocator tuned: {tuned}.",
        "",
        f"Command: `{command}`",
        "",
        f"| batch B | {header} |",
        "|---:|" + "---:|" * len(kernels),
    ]
    for b in rates[kernels[0]]:
        cells = " | ".join(f"{rates[k][b]:,.0f} ({rates[k][b] / base:,.1f}x)" for k in kernels)
        lines.append(f"| {b} | {cells} |")
    lines += ["", f"Numpy single env (the baseline): {base:,.0f} env-steps/s.", ""]
    for k in kernels:
        if target_batch in rates[k]:
            rate = rates[k][target_batch]
            verdict = "met" if rate >= 2e6 and rate >= 100 * base else "NOT met"
            lines.append(
                f"- Target at B = {target_batch} with `kernel={k}` (>= 2,000,000 env-steps/s "
                f"through `env.step` and >= 100x the numpy loop): **{verdict}** "
                f"({rate:,.0f}/s, {rate / base:,.0f}x)."
            )
    lines.append(END)
    return "\n".join(lines)


def write_section(path: Path, section: str, what: str = "env",
                  title: str = "Env throughput") -> None:  # fmt: skip
    """Replaces ``what``'s marked section of ``path`` (or appends it under ``title``)."""
    start, end = f"<!-- bench:{what}:start -->", f"<!-- bench:{what}:end -->"
    if not section.startswith(start):
        section = f"{start}\n{section}\n{end}"
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    if start in text and end in text:
        head, rest = text.split(start, 1)
        text = head + section + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + f"\n\n## {title}\n\n" + section + "\n"
    path.write_text(text)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m uav_torchrl.bench")
    parser.add_argument("what", choices=["env", "meta", "train", "offpolicy"],
                        help="what to benchmark")  # fmt: skip
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--kernels", nargs="+", default=["torch", "cpp"],
                        choices=["torch", "cpp"],
                        help="env kernels to measure (cpp only on --device cpu)")  # fmt: skip
    parser.add_argument("--write", type=Path, help="markdown file whose bench section to update")
    parser.add_argument("--json", type=Path, help="meta: write the measurements as JSON")
    parser.add_argument("--repeats", type=int, default=3,
                        help="meta, train, offpolicy: repeats (medians)")  # fmt: skip
    parser.add_argument("--settings", nargs="+", default=list(train_bench.SETTINGS),
                        help="train: the trainer presets of CADRL's parts")  # fmt: skip
    parser.add_argument("--no-meta", action="store_true", help="train: without MLCADRL's part")
    parser.add_argument("--frames", type=int, default=50_176,
                        help="offpolicy: CartPole frames (whole batches of 256)")  # fmt: skip
    parser.add_argument("--uav-frames", type=int, default=20_000,
                        help="offpolicy: frames of each UAV agent's run")  # fmt: skip
    args = parser.parse_args(argv)
    tuned = tune_allocator()
    command = "python -m uav_torchrl.bench " + shlex.join(sys.argv[1:] if argv is None else argv)
    if args.what == "train":
        _train(args, command)
        return
    if args.what == "offpolicy":
        results = offpolicy.run(args.frames, args.repeats, args.uav_frames)
        _report(args, results, offpolicy.markdown, command, "Off-policy training speed (issue 29)")
        return
    if args.what == "meta":
        results = meta.run(repeats=args.repeats, device=args.device)
        _report(args, results, meta.markdown, command, "MLCADRL meta-iteration")
        return
    kernels = tuple(k for k in args.kernels if k == "torch" or args.device == "cpu")
    if not kernels:
        parser.error(f"--kernels {' '.join(args.kernels)}: kernel=cpp runs on the CPU only")
    results = run(args.batch_sizes, args.seconds, args.device, kernels)
    section = markdown(results, command, tuned)
    print(section)
    if args.write:
        write_section(args.write, section)


def _report(args: argparse.Namespace, results: dict, markdown_of: Callable[..., str],
            command: str, title: str) -> None:  # fmt: skip
    """Prints ``args.what``'s section, writes its JSON (``--json``) and its section of the
    markdown file (``--write``, under ``title`` when it has none yet)."""
    section = markdown_of(results, command, f"{date.today().isoformat()}, {machine()}")
    print(section)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    if args.write:
        write_section(args.write, section, args.what, title)


def _train(args: argparse.Namespace, command: str) -> None:
    """``bench train``: CADRL's parts per setting, then MLCADRL's meta-iteration."""
    when = f"{date.today().isoformat()}, {machine()}"
    results = {s: train_bench.cadrl_parts(s, args.repeats) for s in args.settings}
    section = train_bench.markdown(results, command, when)
    out: dict = {"cadrl": results}
    if not args.no_meta:
        out["mlcadrl"] = meta.run(repeats=args.repeats, device=args.device)
        section += "\n\n**MLCADRL's meta-iteration** (the paper's sizes):\n\n"
        section += meta.markdown(out["mlcadrl"], command, when)
    print(section)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    if args.write:
        write_section(args.write, section, "train", "Training iteration: parts and floors")


if __name__ == "__main__":
    main()
