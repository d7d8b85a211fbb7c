"""Training throughput of the AssembleRL-2D model against its bound (``python -m baselines bench``).

Two measurements in one process, at a budget's image size, batch and torch threads
(the ``cpu`` budget: 64 px, batch 16, threads = the cores), under the training's
:func:`baselines.assemblerl2d.training.torch_context` (deterministic algorithms):

``train_pairs_per_s``
    :func:`baselines.assemblerl2d.training.train_model` (augmentation, normalization, ResNet18 +
    point encoder + MLP forward, focal loss, backward, AdamW step, bookkeeping) over
    inputs prepared as the baseline prepares them (per-state point-encoder inputs cached
    by :func:`baselines.assemblerl2d.training.attach_geometry`; that one-off cost is ``prepare_s``).
``resnet18_images_per_s``
    The bound: a bare torchvision ResNet18 (one output) forward, backward and AdamW
    step (:func:`baselines.assemblerl2d.training.make_optimizer`, as the training's) on a ready
    float batch of the same size.

The two alternate, round by round (the order swapped every round), and each is the
median over rounds; ``ratio`` is the median of the rounds' quotients (a round's two
measurements are adjacent in time, so load from other processes weighs on both alike;
on the shared machine the load changed 50-fold between rounds, which the quotient of
the medians, ``ratio_of_medians``, does not survive). Inputs are synthetic (seeded
drawings and clouds: the step's cost does not depend on their content) unless
``--data`` names a built dataset, whose conformity training pairs are then used.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from builder.errors import ConfigError
from builder.geometry import rng_for

#: Point encoders by baseline family, for ``--encoder``.
ENCODERS = ("ppfnet", "pointnet2")


def synthetic_inputs(settings, n_states: int = 512, n_pairs: int = 2048, seed: int = 0):
    """Inputs of seeded random drawings and clouds, shaped as the baseline's.

    Returns a :class:`baselines.assemblerl2d.training.Inputs` with ``n_states`` clouds of
    ``settings.n_points`` points, as many drawings (line-like: white with dark
    strokes), and ``n_pairs`` pairs between them.
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import Inputs

    rng = np.random.default_rng(seed)
    s = 256
    images = np.full((n_states, s, s), 255, np.uint8)
    for img in images:  # a few strokes each, like a line drawing
        for r, c in rng.integers(20, s - 60, (8, 2)):
            img[r : r + 40, c] = 0
            img[r, c : c + 40] = 0
    pts = (rng.random((n_states, settings.n_points, 3), np.float32) - 0.5) * 0.5
    nrm = rng.normal(size=(n_states, settings.n_points, 3)).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    return Inputs(
        view_index=torch.from_numpy(rng.integers(0, n_states, n_pairs)),
        state_index=torch.from_numpy(rng.integers(0, n_states, n_pairs)),
        labels=torch.from_numpy((rng.random(n_pairs) < 0.5).astype(np.float32)),
        classes=np.array(["chair"] * n_pairs, dtype=object),
        views=models.prepare_views(images, settings.image_size),
        points=torch.from_numpy(pts),
        normals=torch.from_numpy(nrm),
    )


def dataset_inputs(root: str | Path, settings, n_pairs: int = 2048):
    """Inputs of (a fixed sample of) a built dataset's conformity training pairs."""
    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import load_inputs

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.data import BenchmarkData

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.registry import get_task

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.runner import cap_pairs

    data = BenchmarkData(root)
    pairs = get_task("conformity").pairs(data, "train")
    return load_inputs(cap_pairs(pairs, n_pairs, rng_for("baselines-bench")), settings,
                       cache=False)


def run(*, budget: str = "cpu", encoder: str = "ppfnet", rounds: int = 7, steps: int = 12,
        data: str | Path | None = None, threads: int | None = None) -> dict:
    """Measure both rates (see the module docstring); returns the figures."""
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    import torchvision

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from baselines.assemblerl2d import encoder_kwargs, settings_for, threads_of

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d import training as T

    if encoder not in ENCODERS:
        raise ConfigError(f"--encoder {encoder!r}: expected one of {', '.join(ENCODERS)}")
    if rounds < 1 or steps < 1:
        raise ConfigError("--rounds and --steps: expected >= 1")
    s = settings_for(budget)
    n_threads = threads or threads_of(s)
    b = s.batch_size
    load0 = os.getloadavg()
    with T.torch_context("cpu", n_threads):
        t0 = time.perf_counter()
        inputs = synthetic_inputs(s) if data is None else dataset_inputs(data, s)
        load_s = time.perf_counter() - t0
        kwargs = encoder_kwargs(encoder, s)
        net = T.new_net(encoder, kwargs, 8)
        t0 = time.perf_counter()
        inputs = T.attach_geometry(inputs, net.points)
        prepare_s = time.perf_counter() - t0

        bare = T.new_net(encoder, kwargs, 8).image  # the same ResNet18, random weights
        bare.fc = torch.nn.Linear(512, 1)
        opt = T.make_optimizer(bare.parameters())
        g = torch.Generator().manual_seed(0)
        x = torch.randn(b, 3, s.image_size, s.image_size, generator=g)
        y = (torch.rand(b, generator=g) < 0.5).float()

        def train_round() -> float:
            t = time.perf_counter()
            T.train_model(net, inputs, None, epochs=1, pairs_per_epoch=steps * b, settings=s,
                          torch_seed=8, device="cpu", label="bench", log=False)
            return steps * b / (time.perf_counter() - t)

        def resnet_round() -> float:
            t = time.perf_counter()
            for _ in range(steps):
                loss = torch.nn.functional.binary_cross_entropy_with_logits(
                    bare(x).squeeze(-1), y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            return steps * b / (time.perf_counter() - t)

        train_round(), resnet_round()  # warm-up: first calls allocate and pick kernels
        train, resnet = [], []
        for r in range(rounds):
            order = (train_round, resnet_round) if r % 2 == 0 else (resnet_round, train_round)
            for f in order:
                (train if f is train_round else resnet).append(f())
    tr, rn = statistics.median(train), statistics.median(resnet)
    ratios = [a / b for a, b in zip(train, resnet, strict=True)]
    return {
        "train_pairs_per_s": round(tr, 2),
        "resnet18_images_per_s": round(rn, 2),
        "ratio": round(statistics.median(ratios), 3),
        "ratio_of_medians": round(tr / rn, 3),
        "rounds": {"train_pairs_per_s": [round(v, 2) for v in train],
                   "resnet18_images_per_s": [round(v, 2) for v in resnet],
                   "ratio": [round(v, 3) for v in ratios]},
        "budget": budget, "encoder": encoder, "image_size": s.image_size, "batch_size": b,
        "n_points": s.n_points, "threads": n_threads, "steps_per_round": steps,
        "inputs": "synthetic" if data is None else str(data),
        "load_s": round(load_s, 3), "prepare_s": round(prepare_s, 3),
        "loadavg_before": [round(v, 2) for v in load0],
        "loadavg_after": [round(v, 2) for v in os.getloadavg()],
        "torch": torch.__version__, "torchvision": torchvision.__version__,
        "cpu": platform.processor() or platform.machine(),
    }


def main(args) -> int:
    fig = run(budget=args.budget, encoder=args.encoder, rounds=args.rounds, steps=args.steps,
              data=args.data, threads=args.threads)
    print(f"assemblerl2d ({fig['encoder']}) training step, budget {fig['budget']}: "
          f"{fig['image_size']} px, batch {fig['batch_size']}, {fig['n_points']} points, "
          f"{fig['threads']} threads, {fig['inputs']} inputs")
    print(f"  training      {fig['train_pairs_per_s']:8.1f} pairs/s   rounds "
          f"{fig['rounds']['train_pairs_per_s']}")
    print(f"  bare ResNet18 {fig['resnet18_images_per_s']:8.1f} images/s  rounds "
          f"{fig['rounds']['resnet18_images_per_s']}")
    print(f"  ratio {fig['ratio']:.3f} (median of the rounds' {fig['rounds']['ratio']}; "
          f"target >= 0.8); point-encoder inputs prepared in "
          f"{fig['prepare_s']:.2f} s; load average {fig['loadavg_before']} -> "
          f"{fig['loadavg_after']}")
    if args.json:
        print(json.dumps(fig, sort_keys=True))
    sys.stdout.flush()
    return 0
