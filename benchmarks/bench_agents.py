"""Comparison of exploration policies: coverage of random walk, forward-turn, frontier and PPO.

On held-out val scenes (split indices ``--first-scene ..``, disjoint from the training scenes and
from the scenes ``EvalCallback`` watched), ``--steps``-step episodes, every agent from the same
start pose per episode:

1. the oracle mapper: random walk, forward-turn, frontier and the PPO policy of ``--model``;
2. the GPOcc++ mapper (``--gpocc-checkpoint``) for frontier and PPO, with IoU / mIoU, when the
   checkpoint exists (the report says so otherwise);
3. PPO training throughput (env steps/s) with 1 and 2 workers (``bench_ppo_throughput.measure``).

Writes ``benchmarks/results/agents.md`` and the coverage plots next to it, and prints the report.
The PPO policy is trained by (or with ``--train`` here, with the same settings)::

    nice -n 10 .venv/bin/python -m agents.sb3.train_cli --total-timesteps 60000 --time-limit-s 3000 \\
        --n-envs 2 --output-dir runs/bench_ppo --seed 0 --eval-freq 10000 --checkpoint-freq 5000

Usage:
    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/bench_agents.py --model runs/bench_ppo/policy.pt
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench_ppo_throughput beside this file

import numpy as np
import torch

from agents.evaluation.report import markdown_report, plot_curves
from agents.evaluation.runner import EvalResults, PolicyEvalConfig, run_scripted_eval
from agents.sb3 import TRUST_PICKLE_HELP
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.train import train_policy
from gpocc_env.core.config_flags import add_config_flags
from perception.default_checkpoint import DEFAULT_CHECKPOINT

RESULTS = Path(__file__).resolve().parent / "results"
TRAIN_ARGS = "--total-timesteps 60000 --time-limit-s 3000 --n-envs 2 --output-dir runs/bench_ppo --seed 0 --eval-freq 10000 --checkpoint-freq 5000"
TRAIN_COMMAND = f"nice -n 10 .venv/bin/python -m agents.sb3.train_cli {TRAIN_ARGS}"


def _mean_at_end(results: EvalResults, agent: str, key: str = "ratio") -> float:
    return float(np.mean([getattr(r, key)[-1] for r in results.by_agent(agent)]))


def _mean_over_steps(results: EvalResults, agent: str) -> float:
    return float(np.mean([np.mean(r.ratio) for r in results.by_agent(agent)]))


def verdict(results: EvalResults, ppo: str) -> list[str]:
    """Sentences comparing PPO with each scripted agent, from the measured numbers."""
    lines = []
    p_end, p_auc = _mean_at_end(results, ppo), _mean_over_steps(results, ppo)
    for other in ("random", "forward_turn", "frontier"):
        o_end, o_auc = _mean_at_end(results, other), _mean_over_steps(results, other)
        word = (
            "beats"
            if p_end > o_end and p_auc > o_auc
            else ("does not beat" if p_end <= o_end and p_auc <= o_auc else "is mixed against")
        )
        lines.append(
            f"- PPO {word} `{other}`: final ratio {p_end:.3f} vs {o_end:.3f}, mean ratio over steps {p_auc:.3f} vs {o_auc:.3f}."
        )
    return lines


def _training_section(model: Path) -> list[str]:
    summary_path = model.parent / "summary.json"
    config_path = model.parent / "train_config.json"
    out = ["## PPO training run", ""]
    if summary_path.is_file():
        s = json.loads(summary_path.read_text())
        out.append(
            f"- {s['algo']}, {s['timesteps']} env steps in {s['seconds']:.0f} s ({s['steps_per_s']:.1f} env steps/s, "
            f"{s['n_envs']} workers, `nice -n 10` on a CPU shared with other jobs)."
        )
    if config_path.is_file():
        c = PolicyTrainConfig.load_json(config_path)
        e = c.env
        out.append(
            f"- Observations {list(e.observation_keys)}, {e.image_size} px, reward `{e.reward}` "
            f"({e.coverage_weight} per m² of new explored floor), training episodes of {e.max_episode_steps} steps "
            f"on train scenes {c.train_scenes.indices}; hyper-parameters {c.hyperparameters()}; time limit {c.time_limit_s} s."
        )
    out += [
        f"- Model: `{model}` (the final policy, not the EvalCallback best, to keep model selection off val).",
        f"- Command: `{TRAIN_COMMAND}`",
        "",
    ]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--model",
        type=Path,
        default=Path("runs/bench_ppo/policy.pt"),
        help="the policy: policy.pt (weights only) or, with --trust-pickle, an SB3 model.zip",
    )
    p.add_argument("--train", action="store_true", help="train the PPO policy first (the command above)")
    add_config_flags(
        p,
        PolicyEvalConfig,
        only=("trust_pickle", "episodes", "scenes", "first_scene", "steps", "seed"),
        defaults={"episodes": 4, "scenes": 4, "first_scene": 100},
        help_overrides={"trust_pickle": TRUST_PICKLE_HELP},
    )
    p.add_argument("--gpocc-checkpoint", type=Path, default=Path(DEFAULT_CHECKPOINT))
    p.add_argument(
        "--gpocc-episodes",
        type=int,
        default=None,
        help="default --episodes (GPOcc++ is ~0.7 s/step on a CPU)",
    )
    p.add_argument("--gpocc-steps", type=int, default=None, help="default --steps")
    p.add_argument("--no-throughput", action="store_true")
    p.add_argument("--output", type=Path, default=RESULTS / "agents.md")
    args = p.parse_args()
    torch.set_num_threads(1)  # batch-1 policy inference; more threads only spin on a busy CPU

    if args.train:
        from agents.sb3.train_cli import build_parser, config_from_args

        train_policy(
            config_from_args(build_parser().parse_args(TRAIN_COMMAND.split("train_cli ")[1].split()))
        )
    if not args.model.is_file():
        raise SystemExit(f"no PPO model at {args.model}; train it with `{TRAIN_COMMAND}` or pass --train")

    args.output.parent.mkdir(parents=True, exist_ok=True)
    base = dict(split="val", scenes=args.scenes, first_scene=args.first_scene, episodes=args.episodes, steps=args.steps, seed=args.seed, image_size=64, metric_every=50, trust_pickle=args.trust_pickle)  # fmt: skip
    ppo = f"ppo={args.model}"
    t0 = time.perf_counter()
    oracle = run_scripted_eval(
        ["random", "forward_turn", "frontier", ppo], PolicyEvalConfig(mapper="oracle", **base)
    )
    oracle_s = time.perf_counter() - t0
    plot_curves(oracle, args.output.with_name("agents_oracle.png"))

    lines = [
        "# Exploration agents: comparison of policies",
        "",
        f"Reproduce: `{TRAIN_COMMAND}` then `PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/bench_agents.py "
        f"--model {args.model} --episodes {args.episodes} --scenes {args.scenes} --first-scene {args.first_scene} --steps {args.steps}"
        + (f" --gpocc-episodes {args.gpocc_episodes}" if args.gpocc_episodes else "")
        + (f" --gpocc-steps {args.gpocc_steps}" if args.gpocc_steps else "")
        + "`.",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPU threads (shared while measured).",
        "",
        *_training_section(args.model),
        "## Oracle mapper",
        "",
        f"Val scenes {args.first_scene}..{args.first_scene + args.scenes - 1} (held out from training and from EvalCallback), "
        f"{args.episodes} episode(s) of {args.steps} steps per agent, same start per episode for every agent, "
        f"PPO sampling its actions. Evaluation took {oracle_s:.0f} s. Plot: `agents_oracle.png`.",
        "",
        *verdict(oracle, "ppo"),
        "",
        markdown_report(oracle, "Oracle mapper").split("\n", 2)[2],
    ]

    def flush() -> None:  # the report so far, so that a long GPOcc++ run leaves the rest on disk
        args.output.write_text("\n".join(lines) + "\n")

    lines += ["## PPO training throughput", ""]
    if args.no_throughput:
        lines += ["Skipped (`--no-throughput`); run `benchmarks/bench_ppo_throughput.py`.", ""]
    else:
        from bench_ppo_throughput import measure

        lines += [
            "| workers | env steps/s (steady) | env steps/s (start-up included) |",
            "| --- | --- | --- |",
        ]
        for w in (1, 2):
            steady, whole = measure(w, n_steps=128, rollouts=3)
            lines.append(f"| {w} | {steady:.1f} | {whole:.1f} |")
        lines += [
            "",
            "64 px, oracle mapper, n_steps 128 per worker, 3 rollouts (the first is warm-up), PPO updates included.",
            "",
        ]
    flush()

    lines += ["## GPOcc++ mapper", ""]
    if args.gpocc_checkpoint.is_file():
        torch.set_num_threads(os.cpu_count() or 1)  # the mapper's network is the cost here
        g_eps, g_steps = args.gpocc_episodes or args.episodes, args.gpocc_steps or args.steps
        g_base = {**base, "episodes": g_eps, "steps": g_steps}
        t0 = time.perf_counter()
        gp = run_scripted_eval(
            ["frontier", ppo],
            PolicyEvalConfig(mapper="gpocc", mapper_checkpoint=str(args.gpocc_checkpoint), **g_base),
        )
        plot_curves(gp, args.output.with_name("agents_gpocc.png"))
        lines += [
            f"Checkpoint `{args.gpocc_checkpoint}`; {g_eps} episode(s) of {g_steps} steps per agent (same scenes and starts "
            f"as above); took {time.perf_counter() - t0:.0f} s. Plot: `agents_gpocc.png`.",
            "",
            markdown_report(gp, "GPOcc++ mapper").split("\n", 2)[2],
        ]
    else:
        lines += [
            f"Not run: no GPOcc++ checkpoint at `{args.gpocc_checkpoint}` (train one, then rerun this script).",
            "",
        ]

    flush()
    print(args.output.read_text())
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
