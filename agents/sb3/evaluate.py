"""Evaluate a saved SB3 policy through the same scripted-walk evaluation as the scripted agents.

``python -m agents.sb3.evaluate runs/ppo/policy.pt --episodes 3 --steps 500 [--compare random frontier]``
runs the policy (and optionally scripted agents from the same starts) on held-out scenes with the
image size the policy was trained on, and writes the evaluation's table, plot and JSON. The policy is
a weights-only ``policy.pt`` (with its ``policy.json``); an SB3 ``.zip`` loads only with
``--trust-pickle``, since its pickled data can run code.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import replace
from pathlib import Path

from agents.evaluation.cli import add_eval_arguments, eval_config_from_args, publish_results
from agents.evaluation.runner import EvalResults, PolicyEvalConfig, run_scripted_eval
from agents.sb3.policy_agent import PolicyAgent
from gpocc_env.core.cli import run_cli


def evaluate_saved_policy(
    model_path: str | Path,
    config: PolicyEvalConfig | None = None,
    compare: tuple[str, ...] = (),
    label: str = "policy",
    trust_pickle: bool = False,
) -> EvalResults:
    """Run the policy at ``model_path`` (and the scripted agents in ``compare``) through :func:`run_scripted_eval`.

    The evaluation's image size is taken from the run's ``train_config.json`` when it is there.
    ``trust_pickle`` allows an SB3 ``.zip`` (its pickles run code when loaded).
    """
    agent = PolicyAgent.load(
        model_path,
        deterministic=bool(config and config.deterministic_policies),
        name=label,
        trust_pickle=trust_pickle or bool(config and config.trust_pickle),
    )
    config = config or PolicyEvalConfig()
    if agent.train_config is not None:
        config = replace(config, image_size=agent.train_config.env.image_size)
    from agents.evaluation.runner import resolve_agents

    factories = resolve_agents(list(compare)) if compare else {}
    factories[label] = lambda seed: agent
    return run_scripted_eval(factories, config)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    p = argparse.ArgumentParser(
        prog="python -m agents.sb3.evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "model",
        type=Path,
        help="a saved policy: policy.pt (weights only) or, with --trust-pickle, an SB3 .zip",
    )
    p.add_argument("--compare", nargs="*", default=[], help="scripted agents to run from the same starts")
    p.add_argument("--label", default="policy")
    add_eval_arguments(p, output_dir="outputs/eval_policy")
    args = p.parse_args(argv)
    config = eval_config_from_args(args)

    def run() -> None:
        publish_results(evaluate_saved_policy(args.model, config, tuple(args.compare), args.label))

    return run_cli(run, p, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
