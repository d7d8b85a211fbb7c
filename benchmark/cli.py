"""``python -m benchmark``: evaluate baselines, export the leaderboard, score outside models.

Expected errors (:class:`builder.errors.Assembly2DError`) print one line and exit
non-zero; anything else is a bug and keeps its traceback.

Over 600 lines because the subcommands share their option helpers (the ``learned2d``
reward's options serve ``evaluate``, ``bench-env``, ``rank-decisions`` and
``rank-finals``); the work
itself lives in the modules each command imports lazily.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from builder import cliargs
from builder.errors import AssetError, ConfigError, DatasetError, run_cli

log = logging.getLogger(__name__)

EXAMPLES = """
  python -m benchmark evaluate --budget smoke                 # every task and baseline
  python -m benchmark evaluate --tasks conformity --baselines silhouette,bias-probe --seeds 0,1
  python -m benchmark evaluate --tasks assembly-thesis --baselines ppo-oracle3d \\
      --checkpoint results/models/assembly-thesis__ppo-oracle3d__seed0   # reuse a policy
  python -m benchmark leaderboard --format md                 # the table for a paper
  python -m benchmark score --task conformity --predictions preds.csv --results results
  python -m benchmark list                                    # tasks, baselines, options
  python -m benchmark rank-decisions --reward learned2d --furniture chair_ivar_0668
                                              # where a reward ranks a wrong attach first
  python -m benchmark rank-finals --reward learned2d --furniture chair_ivar_0668
                                              # complete states it ranks above the right one
  python -m benchmark -q evaluate --budget smoke              # warnings and tables only
"""

#: The hard tier is meant to defeat the bias probe (docs/design.md: AUROC <= 0.6 there).
BIAS_LIMIT = 0.6


def _open_data(path: str | None, assets: str | None = None):
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.data import ASSETS_MEMO, BenchmarkData, find_dataset

    data = BenchmarkData(path if path is not None else find_dataset())
    if assets:  # tasks that extend the dataset from the meshes (conformity-ivar) read them
        data.memo[ASSETS_MEMO] = assets
    return data


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds {text!r}: expected comma-separated integers") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"--seeds {text!r}: expected non-negative integers")
    return list(dict.fromkeys(seeds))


#: Shortcut flags of evaluate -> the baseline option they set.
OPTION_FLAGS = {"checkpoint": "checkpoint", "resnet_weights": "resnet_weights",
                "point_weights": "point_weights"}


def _options(args, baselines: list[str]) -> dict[str, str]:
    """Option values from ``--option name=value`` and the shortcut flags, checked.

    Every name must be declared by at least one of the selected baselines.
    """
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.registry import get_baseline

    opts: dict[str, str] = {}
    for text in args.option or []:
        name, sep, value = text.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not name:
            raise ConfigError(f"--option {text!r}: expected name=value")
        opts[name] = value
    for attr, name in OPTION_FLAGS.items():
        value = getattr(args, attr, None)
        if value is not None:
            opts[name] = value
    def declared(b: str) -> dict:
        return getattr(get_baseline(b), "options", None) or {}  # policies may declare none

    for name in opts:
        if not any(name in declared(b) for b in baselines):
            takers = {b: sorted(declared(b)) for b in baselines if declared(b)}
            hint = "; ".join(f"{b} takes {', '.join(o)}" for b, o in takers.items())
            raise ConfigError(
                f"option {name!r}: no selected baseline takes it"
                + (f" ({hint})" if hint else " (the selected baselines take no options)"))
    return opts


def _parse_options(texts: list[str]) -> dict[str, str]:
    """``name=value`` strings -> a dict (the baseline checks the names)."""
    opts: dict[str, str] = {}
    for text in texts:
        name, sep, value = text.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not name:
            raise ConfigError(f"--reward-option {text!r}: expected name=value")
        opts[name] = value
    return opts


def _brief(rec: dict) -> dict:
    """The headline numbers of a record."""
    def pick(m):
        return {k: m[k] for k in ("accuracy", "balanced_accuracy", "auroc",
                                  "average_precision", "f1")} | {"n": m["n"]}

    return {"task": rec["task"], "baseline": rec["baseline"], "seed": rec["seed"],
            "split": rec["split"], "metrics": pick(rec["metrics"]),
            "hard": pick(rec["hard"]["metrics"])}


def _fmt(m: dict) -> str:
    v, ci = m["value"], m["ci95"]
    if v is None:
        return "–"
    return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{v:.3f}"


# ----------------------------------------------------------------------- commands
def _training_line(rec: dict) -> str | None:
    """A conformity result's training throughput, for the console; ``None`` when it
    records no training rate."""
    rate = rec["timings"].get("train_pairs_per_s")
    if rate is None:
        return None
    tr = rec.get("training") or {}
    rss = tr.get("peak_rss_mb")  # only the baselines that measure it report it
    return (f"    training: {rate:.1f} pairs/s on {rec['budget']['device']}, "
            f"{(tr.get('throughput') or {}).get('train_pairs', '?')} pairs"
            + ("" if rss is None else f", peak RSS {rss:.0f} MiB"))


def _split_runs(args, console) -> tuple[list, list, list, list]:
    """Selected (conformity tasks, conformity baselines, assembly tasks, policies).

    A task runs with the selected baselines of its kind; a defaulted ``--tasks`` skips
    the assembly tasks (with a note) where no IKEA assets are found.
    """
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.registry import BASELINES, TASKS

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import assets as assets_mod

    tasks = TASKS.resolve(args.tasks)
    baselines = BASELINES.resolve(args.baselines)
    kind = {t: getattr(TASKS.get(t), "kind", "conformity") for t in tasks}
    bkind = {b: getattr(BASELINES.get(b), "task_kind", "conformity") for b in baselines}
    conf_t = [t for t in tasks if kind[t] == "conformity"]
    asm_t = [t for t in tasks if kind[t] == "assembly"]
    conf_b = [b for b in baselines if bkind[b] == "conformity"]
    pols = [b for b in baselines if bkind[b] == "assembly"]
    if asm_t and pols and args.tasks is None:
        try:  # fetches the pinned models when nothing local has them
            assets_mod.resolve(args.assets)
        except AssetError as exc:
            log.warning("note: %s: skipping %s", exc, ", ".join(asm_t))
            asm_t = []
    if not ((conf_t and conf_b) or (asm_t and pols)):
        raise ConfigError(
            f"no baseline fits the tasks: tasks {', '.join(tasks)} "
            f"({', '.join(sorted(set(kind.values())))}), baselines {', '.join(baselines)} "
            f"({', '.join(sorted(set(bkind.values())))})")
    for t, bs in ((conf_t, conf_b), (asm_t, pols)):
        if t and not bs and args.tasks is not None:
            log.warning("note: no selected baseline fits %s", ", ".join(t))
    return (conf_t if conf_b else [], conf_b if conf_t else [],
            asm_t if pols else [], pols if asm_t else [])


def _cmd_evaluate(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark import runner

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.budget import get_budget, resolve_device

    console = Console(stderr=True)
    conf_t, conf_b, asm_t, pols = _split_runs(args, console)
    seeds = _seeds(args.seeds)
    options = _options(args, conf_b + pols)
    budget = get_budget(args.budget)
    device = resolve_device(args.device)
    results_dir = Path(args.results)
    records = []
    if conf_t:
        data = _open_data(args.data, args.assets)
        if args.tasks is None:  # every task: those this dataset cannot serve are skipped
            # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
            from benchmark.registry import get_task

            skip = [t for t in conf_t if not get_task(t).applies(data)]
            if skip:
                log.warning("note: %s has no data for %s: skipped", data.root, ", ".join(skip))
            conf_t = [t for t in conf_t if t not in skip]
            # tasks that extend the dataset from the meshes, where no IKEA assets are found
            meshes = [t for t in conf_t if getattr(get_task(t), "needs_assets", False)]
            if meshes:
                # lazy: a subcommand's own dependencies: keeps the CLI's start-up fast
                from builder import assets as assets_mod

                try:
                    assets_mod.resolve(args.assets)
                except AssetError as exc:
                    log.warning("note: %s: skipping %s", exc, ", ".join(meshes))
                    conf_t = [t for t in conf_t if t not in meshes]
        preds = results_dir / "predictions" if args.save_predictions else None
        log.info("dataset %s %s (%s); tasks %s; baselines %s; seeds %s; budget %s; device %s",
                 data.name, data.version, data.root, ", ".join(conf_t), ", ".join(conf_b),
                 seeds, budget.name, device)

        def done(rec):
            hard = rec["hard"]["metrics"]["auroc"]
            console.print(
                f"  {rec['task']} / {rec['baseline']} / seed {rec['seed']}: AUROC "
                f"{_fmt(rec['metrics']['auroc'])}, hard {_fmt(hard)} "
                f"({rec['timings']['total_s']:.1f} s)", soft_wrap=True)
            line = _training_line(rec)
            if line is not None:
                console.print(line, soft_wrap=True)
            if rec["baseline"] == "bias-probe" and (hard["value"] or 0) > BIAS_LIMIT:
                log.warning("  warning: bias-probe reaches AUROC %.3f > %s on the hard tier of "
                            "%s: trivial cloud statistics still separate it",
                            hard["value"], BIAS_LIMIT, rec["task"])

        conf = runner.evaluate(data, conf_t, conf_b, seeds, budget, device,
                               results_dir=results_dir, predictions_dir=preds, on_result=done,
                               options=options)
        table = Table(title=f"{data.name} {data.version}: test split")
        for col in ("task", "baseline", "seed", "AUROC", "AP", "acc.", "hard AUROC", "s",
                    "train pairs/s"):
            table.add_column(col)
        for r in conf:
            m = r["metrics"]
            rate = r["timings"].get("train_pairs_per_s")
            table.add_row(r["task"], r["baseline"], str(r["seed"]), _fmt(m["auroc"]),
                          _fmt(m["average_precision"]), _fmt(m["accuracy"]),
                          _fmt(r["hard"]["metrics"]["auroc"]), f"{r['timings']['total_s']:.1f}",
                          "–" if rate is None else f"{rate:.1f}")
        Console(width=None if sys.stdout.isatty() else 140).print(table)
        records += conf
    if asm_t:
        records += _evaluate_assembly(args, asm_t, pols, seeds, budget, device, results_dir,
                                      console, options)
    print(f"{len(records)} result(s) in {results_dir}/")
    return 0


def _evaluate_assembly(args, tasks, policies, seeds, budget, device, results_dir, console,
                       options=None):
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark import assembly_tasks

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.registry import get_baseline, get_task

    def checkpoint(policy: str):
        takes = "checkpoint" in (getattr(get_baseline(policy), "options", None) or {})
        return (options or {}).get("checkpoint") if takes else None

    furniture = [s.strip() for s in args.furniture.split(",") if s.strip()] if args.furniture \
        else None
    reward_kwargs = {"learned2d": _learned2d_kwargs(args)}
    if args.reward_seed is not None:
        # a checkpoint refuses another seed's run: this names the one it was trained with
        if not args.reward_checkpoint:
            raise ConfigError("--reward-seed is the seed of a --reward-checkpoint's model; "
                              "without one the reward is trained with each run's seed")
        reward_kwargs["learned2d"]["seed"] = args.reward_seed
    uses_learned2d = any(getattr(get_baseline(p), "reward", None) == "learned2d"
                         for p in policies)
    log.info("assembly: tasks %s; policies %s; seeds %s; budget %s; device %s%s",
             ", ".join(tasks), ", ".join(policies), seeds, budget.name, device,
             f"; learned2d model {args.reward_model}" if uses_learned2d else "")
    # a learned2d model that trains, with no checkpoint: trained as each task says, once
    # per (task, seed), before the policies that use it
    train_reward = (not args.reward_checkpoint and getattr(
        get_baseline(args.reward_model), "trains", False) and uses_learned2d)
    if args.reward_task is not None:
        if not train_reward:
            raise ConfigError("--reward-task names what a learned2d model that trains is "
                              "trained on: it needs a learned2d policy, a --reward-model that "
                              "trains, and no --reward-checkpoint")
        if getattr(get_task(args.reward_task), "kind", "conformity") != "conformity":
            raise ConfigError(f"--reward-task {args.reward_task!r} is not a conformity task")
    data = _open_data(args.data, args.assets) if train_reward else None
    furniture_seed = _furniture_seed(args)  # procedural ids: --data's furniture
    trained: dict = {}
    out = []
    for t in tasks:
        for p in policies:
            for s in seeds:
                rkw, reward_training = reward_kwargs, None
                if train_reward and get_baseline(p).reward == "learned2d":
                    if (t, s) not in trained:
                        log.info("learned2d: training %s for %s, seed %s (%s)",
                                 args.reward_model, t, s, data.root)
                        trained[t, s] = assembly_tasks.train_reward(
                            t, args.reward_model, s, budget, device, data=data,
                            results_dir=results_dir,
                            options=reward_kwargs["learned2d"].get("options"),
                            reward_task=args.reward_task)
                        got = trained[t, s]
                        console.print(
                            f"  {got['task']} / {args.reward_model} / seed {s}: held-out "
                            f"AUROC {_fmt(got['auroc'])} (fit {got['fit_s']:.1f} s) -> "
                            f"{got['checkpoint']}", soft_wrap=True)
                    reward_training = trained[t, s]
                    rkw = {"learned2d": {**reward_kwargs["learned2d"],
                                         "checkpoint": reward_training["checkpoint"]}}
                def each(fid, eps, _t=t, _p=p, _s=s):
                    ok = sum(e["success"] for e in eps)
                    console.print(f"  {_t} / {_p} / seed {_s} / {fid}: success {ok}/{len(eps)}",
                                  soft_wrap=True)

                rec = assembly_tasks.run_one(
                    t, p, s, budget, device, assets=args.assets, furniture=furniture,
                    reward_kwargs=rkw, episodes=args.episodes,
                    results_dir=results_dir, record_dir=args.record, on_furniture=each,
                    checkpoint=checkpoint(p), reward_training=reward_training,
                    options=options, furniture_seed=furniture_seed)
                m = rec["metrics"]
                console.print(
                    f"  {t} / {p} / seed {s}: success {_fmt(m['success_rate'])}, correct "
                    f"connections {_fmt(m['correct_connection_rate'])} "
                    f"({rec['timings']['total_s']:.1f} s)", soft_wrap=True)
                out.append(rec)
    table = Table(title="assembly")
    for col in ("task", "policy", "seed", "success", "correct conn.", "ep. length", "s"):
        table.add_column(col)
    for r in out:
        m = r["metrics"]
        table.add_row(r["task"], r["baseline"], str(r["seed"]), _fmt(m["success_rate"]),
                      _fmt(m["correct_connection_rate"]), _fmt(m["episode_length"]),
                      f"{r['timings']['total_s']:.1f}")
    Console(width=None if sys.stdout.isatty() else 140).print(table)
    return out


def _cmd_leaderboard(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark import leaderboard

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.data import BenchmarkData, find_dataset

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.results import load_results

    records = load_results(args.results)
    if args.out is not None:
        cliargs.writable_file(args.out)
    data = None
    if args.format == "html":
        if args.data is not None:
            data = BenchmarkData(args.data)
        else:
            try:
                data = BenchmarkData(find_dataset())
            except DatasetError:
                data = None  # pictures are optional; the page says why they are missing
    text = leaderboard.write(args.format, records, args.out, data)
    if args.out is None:
        sys.stdout.write(text)
    else:
        log.info("wrote %s", args.out)
    return 0


def _cmd_score(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark import predictions, results, runner

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.budget import get_budget

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.registry import get_task

    data = _open_data(args.data)
    task = get_task(args.task)
    pairs = task.pairs(data, task.eval_split)
    scores = predictions.align_scores(args.predictions, pairs.pair_ids)
    budget = get_budget(args.budget)
    record = runner.score_record(
        pairs, scores, baseline=args.name, seed=args.seed, budget=budget, device="cpu",
        timings={"load_s": 0.0, "fit_s": 0.0, "predict_s": 0.0},
        config={"predictions": str(args.predictions)},
    )
    if args.results is not None:
        path = results.write_result(record, args.results)
        log.info("wrote %s", path)
    print(json.dumps(record if args.full else _brief(record), indent=2, sort_keys=True))
    return 0


def _add_learned2d_args(group, *, checkpoint_help: str, option_help: str) -> None:
    """The ``learned2d`` reward's options, as ``evaluate`` and ``bench-env`` take them."""
    group.add_argument("--reward-model", default="silhouette", metavar="BASELINE",
                       help="conformity baseline behind the learned2d reward "
                            "(default: silhouette)")
    group.add_argument("--reward-checkpoint", default=None, metavar="FILE", help=checkpoint_help)
    group.add_argument("--reward-option", action="append", default=[], metavar="NAME=VALUE",
                       help=option_help)
    group.add_argument("--reward-draws", type=cliargs.int_range(1, 64), default=1, metavar="K",
                       help="learned2d: clouds scored per state, logits averaged (default 1)")
    group.add_argument("--reward-points", type=cliargs.int_range(16, 1 << 20), default=None,
                       metavar="N", help="learned2d: points of the reward's own cloud of a "
                                         "state (default 2048, the dataset's; the observation "
                                         "keeps its own)")
    group.add_argument("--reward-potential", choices=["score", "logit"], default="score",
                       help="learned2d: the potential is the model's score in [0, 1] (default) "
                            "or its logit (same ranking; wider step rewards where scores "
                            "saturate)")
    group.add_argument("--reward-view", choices=["search", "goal"], default="search",
                       help="learned2d: the model searches the split's azimuths for the "
                            "drawing's view (default, as in the conformity tasks) or scores "
                            "at the goal drawing's own azimuth, which the environment knows "
                            "(a fraction of the cost)")
    group.add_argument("--reward-score-floor", type=cliargs.finite_float, default=None,
                       metavar="F", help="learned2d: scores are clipped to [F, 1 - F] before "
                                         "a logit is taken (default 1e-9; smaller keeps the "
                                         "margins of states the model rejects outright)")


def _learned2d_kwargs(args) -> dict:
    """``Learned2D`` keyword arguments from :func:`_add_learned2d_args`' options (defaults
    left out, so results of default runs record what they did before these options)."""
    kw: dict = {"model": args.reward_model}
    if args.reward_draws != 1:
        kw["draws"] = args.reward_draws
    if args.reward_points is not None:
        kw["n_points"] = args.reward_points
    if args.reward_potential != "score":
        kw["potential"] = args.reward_potential
    if args.reward_view != "search":
        kw["view"] = args.reward_view
    if args.reward_score_floor is not None:
        kw["score_floor"] = args.reward_score_floor
    if args.reward_checkpoint:
        kw["checkpoint"] = args.reward_checkpoint
    options = _parse_options(args.reward_option or [])
    if options:
        kw["options"] = options
    return kw


def _add_env_args(p, *, episodes: int | None, episodes_help: str = "") -> None:
    """The options of the commands that run :class:`benchmark.envs.AssembleEnv` directly
    (``episodes=None``: a command without ``--episodes``)."""
    p.add_argument("--furniture", metavar="IDS", default=None,
                   help="comma-separated ids (default: the 16 version-1 furniture)")
    if episodes is not None:
        p.add_argument("--episodes", type=cliargs.int_range(1, 100_000), default=episodes,
                       help=episodes_help)
    p.add_argument("--reward", choices=["oracle3d", "learned2d", "redraw2d"], default="oracle3d",
                   help="redraw2d: a privileged 2D reference (draws the state's meshes)")
    _add_learned2d_args(p, checkpoint_help="trained weights of a --reward-model that trains",
                        option_help="an option of the --reward-model (repeatable)")
    p.add_argument("--reward-seed", type=cliargs.SEED, default=0, metavar="K",
                   help="learned2d: the reward model's seed, that of its checkpoint "
                        "(default 0)")
    p.add_argument("--n-points", type=cliargs.int_range(16, 1 << 20), default=2048,
                   help="observed cloud size (16 to 1048576)")
    p.add_argument("--assets", metavar="DIR", default=None)
    p.add_argument("--data", metavar="DIR", default=None,
                   help="a build whose procedural furniture the ids name (generated with "
                        "its version seed; default: seed 0)")
    p.add_argument("--json", action="store_true", help="last output line: one JSON object")


def _env_furniture(args) -> list:
    """The environment commands' ``--furniture`` (comma-separated ids, default the 16
    version-1 furniture) loaded."""
    # lazy: the environment (renderer, physics) only when an assembly task runs
    from benchmark.envs import load

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import assets as assets_mod

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.bench import V1_FURNITURE

    ids = [s.strip() for s in args.furniture.split(",") if s.strip()] if args.furniture \
        else list(V1_FURNITURE)
    root = assets_mod.resolve(args.assets, required=False)  # procedural ids need none
    return [load(i, root, _furniture_seed(args)) for i in ids]


def _furniture_seed(args) -> int:
    """The version seed of procedural ids: ``--data``'s when given, else 0."""
    if getattr(args, "data", None) is None:
        return 0
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.data import BenchmarkData

    return BenchmarkData(args.data).version_seed


def _env_reward(args) -> tuple[dict | None, str]:
    """The environment commands' ``--reward`` options: provider kwargs and a title."""
    if args.reward == "learned2d":
        kw = _learned2d_kwargs(args)
        if args.reward_seed:  # evaluate: from --seeds, unless its own --reward-seed
            kw["seed"] = args.reward_seed
        return kw, (
            f"learned2d ({args.reward_model}, {args.reward_draws} draw(s) of "
            f"{args.reward_points or 2048} points"
            f"{', at the goal view' if args.reward_view == 'goal' else ''})")
    # _learned2d_kwargs holds only what differs from the defaults (and the model); the
    # options are checked first so that a malformed one gets this error, not its own
    if args.reward_option or args.reward_seed or set(_learned2d_kwargs(args)) - {"model"}:
        raise ConfigError("--reward-checkpoint/--reward-option/--reward-draws/--reward-points/"
                          "--reward-potential/--reward-view/--reward-score-floor/--reward-seed "
                          "apply to --reward learned2d")
    return None, args.reward


def _print_table(table, figures: dict, *, as_json: bool, width: int) -> int:
    """An environment command's rich table (on stderr under ``--json``, whose last
    stdout line is then ``figures``); ``width`` off a terminal."""
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    out = sys.stderr if as_json else sys.stdout
    Console(file=out, width=None if out.isatty() else width).print(table)
    if as_json:
        print(json.dumps(figures, sort_keys=True))
    return 0


def _cmd_rank_decisions(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.decision_ranks import rank_decisions

    reward_kwargs, what = _env_reward(args)  # its refusals before the meshes load
    furniture = _env_furniture(args)
    console = Console(stderr=True)
    with console.status("walking correct assemblies") as status:
        figures = rank_decisions(furniture, episodes=args.episodes, reward=args.reward,
                                 n_points=args.n_points, reward_kwargs=reward_kwargs,
                                 progress=lambda fid: status.update(f"done {fid}"))
    table = Table(title=f"Right attaches ranked by {what}, {args.episodes} correct "
                        "assemblies each (win: greedy picks a right attach)")
    for col in ("furniture", "parts", "decisions", "valid", "win rate", "MRR",
                "median margin", "episodes won", "win by parts placed"):
        table.add_column(col, justify="left" if col in ("furniture", "win by parts placed")
                         else "right")

    def row(name, r, **kw):
        margin = "" if r["median_margin"] is None else f"{r['median_margin']:.3g}"
        table.add_row(name, str(r.get("parts", "")), str(r["decisions"]),
                      f"{r['median_valid']:g}", f"{r['win_rate']:.3f}",
                      f"{r['mean_reciprocal_rank']:.3f}", margin, f"{r['episodes_won']:.2f}",
                      " ".join(f"{b['win_rate']:.2f}" for b in r.get("by_step", [])), **kw)

    for fid, r in figures["per_furniture"].items():
        if r["decisions"]:
            row(fid, r)
    if figures["all"]["decisions"]:
        row("all", figures["all"], style="bold")
    return _print_table(table, figures, as_json=args.json, width=160)


def _cmd_rank_finals(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.decision_ranks import rank_finals

    reward_kwargs, what = _env_reward(args)  # its refusals before the meshes load
    furniture = _env_furniture(args)
    console = Console(stderr=True)
    with console.status("completing wrong assemblies") as status:
        figures = rank_finals(furniture, wrong_per_step=args.wrong_per_step,
                              reward=args.reward, n_points=args.n_points,
                              reward_kwargs=reward_kwargs,
                              progress=lambda fid: status.update(f"done {fid}"))
    table = Table(title=f"The right complete state ranked by {what} among complete states "
                        f"one wrong attach away ({args.wrong_per_step} wrong attaches a step)")
    for col in ("furniture", "parts", "finals", "at or above", "rank of right",
                "margin", "wrong conn."):
        table.add_column(col, justify="left" if col == "furniture" else "right")

    def cell(v, fmt="{:.3f}"):
        return "" if v is None else fmt.format(v)

    for fid, r in figures["per_furniture"].items():
        table.add_row(fid, str(r["parts"]), str(r["finals"]), cell(r["above"]),
                      cell(r["rank"], "{}"), cell(r["margin"], "{:.3g}"),
                      cell(r["median_wrong"], "{:g}"))
    a = figures["all"]
    if a["furniture"]:
        table.add_row(f"all ({a['furniture']}; right first in {a['first']:.2f})", "", "",
                      cell(a["mean_above"]), "", cell(a["median_margin"], "{:.3g}"), "",
                      style="bold")
    return _print_table(table, figures, as_json=args.json, width=160)


def _cmd_bench_env(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.envbench import bench_env

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import bench

    cpu = bench.single_core()
    reward_kwargs, what = _env_reward(args)  # its refusals before the meshes load
    furniture = _env_furniture(args)
    console = Console(stderr=True)
    with console.status("stepping") as status:
        figures = bench_env(furniture, episodes=args.episodes, policy=args.policy,
                            reward=args.reward, n_points=args.n_points,
                            reward_kwargs=reward_kwargs,
                            progress=lambda fid: status.update(f"done {fid}"))
    figures["cpu"] = cpu
    table = Table(title=f"AssembleEnv.step, {what}, {args.policy} policy, "
                        f"{args.episodes} episodes each (first cold), one core (cpu {cpu})")
    for col in ("furniture", "parts", "actions", "steps", "median ms", "p90 ms", "cpu ms",
                "cold ms", "reset ms"):
        table.add_column(col, justify="left" if col == "furniture" else "right")
    for fid, r in figures["env_per_furniture"].items():
        table.add_row(fid, str(r["parts"]), str(r["actions"]), str(r["steps"]),
                      f"{r['step_ms_median']:.2f}", f"{r['step_ms_p90']:.2f}",
                      f"{r['step_cpu_ms_median']:.2f}", f"{r['step_cold_ms_median']:.2f}",
                      f"{r['reset_ms_median']:.2f}")
    table.add_row("all", "", "", str(figures["env_steps"]),
                  f"{figures['env_step_ms_median']:.2f}", f"{figures['env_step_ms_p90']:.2f}",
                  f"{figures['env_step_cpu_ms_median']:.2f}",
                  f"{figures['env_step_cold_ms_median']:.2f}",
                  f"{figures['env_reset_ms_median']:.2f}", style="bold")
    return _print_table(table, figures, as_json=args.json, width=140)


def _cmd_list(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.registry import BASELINES, TASKS

    for name in TASKS.names():
        print(f"task      {name:20s} {TASKS.get(name).description}")
    for name in BASELINES.names():
        cls = BASELINES.get(name)
        kind = "" if cls.task_kind == "conformity" else f"({cls.task_kind}) "
        print(f"baseline  {name:20s} {kind}{'(trains) ' if cls.trains else ''}"
              f"{cls.description}")
        if getattr(cls, "options", None):
            print(f"          {'':20s} options: {', '.join(sorted(cls.options))}")
    return 0


def parser() -> argparse.ArgumentParser:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.budget import BUDGETS

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.leaderboard import FORMATS

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.cli_common import new_parser

    ap = new_parser("python -m benchmark", __doc__.splitlines()[0], EXAMPLES)
    sub = ap.add_subparsers(dest="command", required=True)
    data_help = "built dataset version folder (default: the newest under data/assembly2d/)"

    p = sub.add_parser("evaluate", help="run baselines on tasks, one result JSON per seed")
    p.add_argument("--data", metavar="DIR", default=None, help=data_help)
    p.add_argument("--tasks", default=None, help="comma-separated task names (default: all)")
    p.add_argument("--baselines", default=None, help="comma-separated names (default: all)")
    p.add_argument("--seeds", default="0", help="comma-separated seeds (default: 0)")
    p.add_argument("--budget", choices=sorted(BUDGETS), default="cpu")
    p.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    p.add_argument("--results", metavar="DIR", default="results")
    p.add_argument("--save-predictions", action="store_true",
                   help="also write <results>/predictions/<task>__<baseline>__seed<k>.csv")
    g = p.add_argument_group("assembly tasks")
    g.add_argument("--assets", metavar="DIR", default=None,
                   help="IKEA furniture XML+STL (default: $ASSEMBLY2D_ASSETS, then the cache)")
    g.add_argument("--furniture", metavar="IDS", default=None,
                   help="comma-separated furniture ids instead of the task's (split 'custom'; "
                        "result files keep the task's name: use another --results folder)")
    g.add_argument("--episodes", type=cliargs.int_range(1, 100_000), default=None,
                   help="episodes per furniture and seed (default: by budget, smoke 3, cpu 20, "
                        "full 100)")
    _add_learned2d_args(g, checkpoint_help=(
        "weights for a learned2d model that trains (default: trained as the task says, e.g. "
        "assembly-thesis on conformity-ivar's train split of --data)"),
        option_help="an option of the --reward-model (repeatable; also used to train it)")
    g.add_argument("--reward-task", metavar="TASK", default=None,
                   help="conformity task a learned2d model that trains is trained on when no "
                        "--reward-checkpoint is given (default: the assembly task's own, "
                        "conformity-progress for assembly, conformity-ivar for "
                        "assembly-thesis)")
    g.add_argument("--reward-seed", type=cliargs.SEED, default=None, metavar="K",
                   help="the seed of the --reward-checkpoint's model (default: each run's "
                        "--seeds value): one fixed reward under policies of several seeds")
    g.add_argument("--record", metavar="DIR", default=None,
                   help="write each furniture's first episode as MCAP under DIR")
    p.add_argument("--option", action="append", metavar="NAME=VALUE",
                   help="a baseline option (repeatable); see 'list' for who takes what")
    p.add_argument("--checkpoint", metavar="PATH", default=None,
                   help="trained model to load instead of training (option checkpoint; for "
                        "PPO a saved .zip or a folder of <furniture>.zip)")
    p.add_argument("--resnet-weights", metavar="PATH", default=None,
                   help="local torchvision ResNet18 state dict (option resnet_weights)")
    p.add_argument("--point-weights", metavar="PATH", default=None,
                   help="pretrained point encoder from 'python -m baselines.pretrain' "
                        "(option point_weights)")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("leaderboard", help="aggregate results into a table or page")
    p.add_argument("--format", choices=FORMATS, default="md")
    p.add_argument("--results", metavar="DIR", default="results")
    p.add_argument("--out", metavar="FILE", default=None, help="default: standard output")
    p.add_argument("--data", metavar="DIR", default=None,
                   help="dataset for the HTML sample pictures (default: the newest built)")
    p.set_defaults(func=_cmd_leaderboard)

    p = sub.add_parser("score", help="score an outside model's predictions file")
    p.add_argument("--task", required=True)
    p.add_argument("--predictions", metavar="FILE", required=True,
                   help="CSV (header pair_id,score) or JSONL ({pair_id, score} per line)")
    p.add_argument("--data", metavar="DIR", default=None, help=data_help)
    p.add_argument("--budget", choices=sorted(BUDGETS), default="cpu",
                   help="sets the bootstrap size (default: cpu, as evaluate)")
    p.add_argument("--name", default="outside", help="baseline name in the result")
    p.add_argument("--seed", type=cliargs.SEED, default=0, help="seed recorded in the result")
    p.add_argument("--results", metavar="DIR", default=None,
                   help="also write <task>__<name>__seed<k>.json here")
    p.add_argument("--full", action="store_true", help="print the whole result record")
    p.set_defaults(func=_cmd_score)

    p = sub.add_parser("bench-env", help="time the assembly environment's steps on one core")
    _add_env_args(p, episodes=10, episodes_help="per furniture (the first is cold)")
    p.add_argument("--policy", choices=["random", "greedy"], default="random")
    p.set_defaults(func=_cmd_bench_env)

    p = sub.add_parser("rank-decisions",
                       help="how a reward ranks the right attaches along correct assemblies")
    _add_env_args(p, episodes=5,
                  episodes_help="correct assemblies walked per furniture (default 5)")
    p.set_defaults(func=_cmd_rank_decisions)

    p = sub.add_parser("rank-finals",
                       help="how a reward ranks the right complete state among complete "
                            "states one wrong attach away (what PPO's return ranks)")
    _add_env_args(p, episodes=None)
    p.add_argument("--wrong-per-step", type=cliargs.int_range(1, 10_000), default=12,
                   metavar="K", help="wrong attaches tried per step of the correct walk "
                                     "(default 12)")
    p.set_defaults(func=_cmd_rank_finals)

    p = sub.add_parser("list", help="registered tasks and baselines")
    p.set_defaults(func=_cmd_list)
    return ap


def main(argv: list[str] | None = None) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.cli_common import setup_logging_from

    args = parser().parse_args(argv)
    setup_logging_from(args)
    return run_cli(_checked, args)


def _checked(args) -> int:
    if getattr(args, "name", None) is not None:
        # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
        from benchmark.registry import NAME_RE

        if not NAME_RE.match(args.name):
            raise ConfigError(f"--name {args.name!r}: lowercase letters, digits, '-' or '.'")
    return args.func(args)
