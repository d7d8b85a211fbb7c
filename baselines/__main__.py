"""``python -m baselines``: tools of the baselines package (``bench``: training throughput)."""

from __future__ import annotations

import argparse
import sys

from builder.errors import run_cli


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m baselines", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser(
        "bench", help="training pairs/s of assemblerl2d vs bare ResNet18 images/s, one run",
        description="Training pairs/s of assemblerl2d and the bare ResNet18 forward+backward+"
                    "AdamW images/s at the same image size, batch and threads, alternating "
                    "rounds, medians (baselines/bench.py).")
    b.add_argument("--budget", default="cpu", help="settings of this budget (default: cpu)")
    b.add_argument("--encoder", default="ppfnet", choices=("ppfnet", "pointnet2"))
    b.add_argument("--rounds", type=int, default=7, help="alternating rounds (default 7)")
    b.add_argument("--steps", type=int, default=12, help="optimizer steps per round (12)")
    b.add_argument("--data", default=None,
                   help="a built dataset folder: time its training pairs (default: synthetic)")
    b.add_argument("--threads", type=int, default=None,
                   help="torch threads (default: the budget's, i.e. the cores at cpu)")
    b.add_argument("--json", action="store_true",
                   help="print the figures as one JSON object on the last line")
    return p


def main(argv: list[str] | None = None) -> int:

    args = build_parser().parse_args(argv)
    if args.command == "bench":
        # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
        from baselines import bench

        return run_cli(bench.main, args)
    return 2  # pragma: no cover - argparse requires a command


if __name__ == "__main__":
    sys.exit(main())
