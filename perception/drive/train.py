"""Training of GPOcc++ on drive clips: ``train_drive(config) -> model checkpoint path`` (resumable).

Per step: one clip (:class:`~perception.drive.dataset.DriveClipDataset`, order from
:func:`perception.training.schedule.batch_indices`), streamed by
:func:`perception.drive.surround.stream_clip`; the paper's objective
(:func:`perception.losses.total_loss`: focal + Lovász + geo / sem scal on every ego-grid voxel, as
SurroundOcc supervises its dense labels, + the depth Huber loss of the last step's six views),
backward, gradient clipping, AdamW with :func:`perception.training.schedule.lr_factor`. The run
folder holds the resumable ``train_state.pt`` (:mod:`perception.training.state`) and ``model.pt``
(:mod:`perception.checkpoints`), written every ``checkpoint_every`` steps.

    python -m perception.drive.train --data /work/gpocc_data/drive/train --out /work/gpocc_data/drive/run
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import torch

from gpocc_env.core.cli import add_debug_flag, run_cli
from perception.checkpoints import save_checkpoint
from perception.drive.config import DriveTrainConfig
from perception.drive.dataset import DriveClipDataset, ego_grid_spec
from perception.drive.mapper import DEFAULTS_KEY
from perception.drive.surround import stream_clip
from perception.losses import LossConfig, total_loss
from perception.losses.focal import class_weights_from_frequencies
from perception.models import GPOccModel
from perception.training.schedule import batch_indices, last_step_of_run, lr_factor
from perception.training.state import STATE_NAME, load_state, restore_rng, save_state
from perception.training.steps import PROB_FLOOR  # keeps sem_scal's BCE finite

logger = logging.getLogger(__name__)

MODEL_NAME = "model.pt"


class DriveTrainer:
    """A training run (see the module docstring)."""

    def __init__(self, config: DriveTrainConfig) -> None:
        self.config = config
        torch.set_num_threads(config.num_threads)
        self.out_dir = Path(config.out_dir)
        torch.manual_seed(config.seed)
        self.model = GPOccModel(config.model_config())
        self.model.train()
        self.optimizer = torch.optim.AdamW(
            self.model.parameters(), lr=config.lr, weight_decay=config.weight_decay
        )
        self.dataset = DriveClipDataset(config.data_dir, config.clip_length, config.image_size)
        self.step = 0
        state = self.out_dir / STATE_NAME
        if config.resume and state.is_file():
            # total_steps may change on resume: the cosine is then laid over the new total from this step
            saved = torch.load(state, map_location="cpu", weights_only=True)["config"].get("total_steps")
            payload = load_state(state, {**config.to_dict(), "total_steps": saved})
            self.model.load_state_dict(payload["model"])
            self.optimizer.load_state_dict(payload["optimizer"])
            restore_rng(payload)
            self.step = int(payload["step"])
            logger.info("resumed %s at step %d", state, self.step)
        self.log_path = self.out_dir / "log.jsonl"

    def train_step(self) -> dict[str, float]:
        c = self.config
        lr = c.lr * lr_factor(self.step, c.total_steps, c.warmup_steps, c.min_lr_ratio)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        (index,) = batch_indices(self.step, len(self.dataset), 1, 1, 0, c.seed, 0)
        item = self.dataset[index]
        batch = {k: v.unsqueeze(0) for k, v in item.items()}
        grid = ego_grid_spec(item["ego_grid_to_world"].numpy(), self.dataset.grid)
        probs, out = stream_clip(self.model, batch, [grid])
        loss, terms = total_loss(
            probs.clamp_min(PROB_FLOOR),
            batch["ego_labels"],
            None,
            c.loss,
            pred_depth=out.predicted_depth,
            gt_depth=batch["depth"][:, -1],
            intrinsics=batch["intrinsics"][:, -1],
        )
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), c.grad_clip)
        self.optimizer.step()
        self.step += 1
        logs = {k: float(v) for k, v in terms.items()}
        logs.update(step=self.step, lr=lr, grad_norm=float(grad_norm))
        return logs

    def save(self) -> Path:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        save_state(self.out_dir / STATE_NAME, self.step, self.config.to_dict(), self.model, self.optimizer)
        extra = {
            "step": self.step,
            "drive_train_config": self.config.to_dict(),
            DEFAULTS_KEY: {"image_size": list(self.config.image_size)},
        }
        return save_checkpoint(self.out_dir / MODEL_NAME, self.model, extra=extra)

    def run(self) -> Path:
        c = self.config
        end = last_step_of_run(c.total_steps, self.step, c.max_steps_this_run)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        t0, s0 = time.perf_counter(), self.step
        with open(self.log_path, "a") as log:
            while self.step < end:
                logs = self.train_step()
                logs["s_per_step"] = (time.perf_counter() - t0) / (self.step - s0)
                log.write(json.dumps(logs) + "\n")
                log.flush()
                if self.step % c.checkpoint_every == 0 and self.step < end:
                    self.save()
        path = self.save()
        logger.info("trained to step %d in %.1f s", self.step, time.perf_counter() - t0)
        return path


def enet_class_weights(dataset: DriveClipDataset) -> tuple[float, ...]:
    """ENet focal weights ``1 / ln(1.02 + f)`` from the ego-grid class frequencies of every step of ``dataset``."""
    counts = torch.zeros(17, dtype=torch.float64)
    for s in range(dataset.num_sequences):
        labels = torch.from_numpy(dataset.sequence(s)["ego_labels"]).long().reshape(-1)
        counts += torch.bincount(labels[labels < 17], minlength=17).double()
    return tuple(round(float(w), 4) for w in class_weights_from_frequencies(counts))


def train_drive(config: DriveTrainConfig) -> Path:
    """Train (or resume) the run ``config`` describes; returns its ``model.pt``."""
    return DriveTrainer(config).run()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m perception.drive.train", description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="train data set folder (python -m perception.data.drive)")
    p.add_argument("--out", required=True, help="run folder (resumed when it holds train_state.pt)")
    p.add_argument("--preset", default="gpocc_pp")
    p.add_argument("--steps", type=int, default=3000, help="total optimiser steps")
    p.add_argument("--max-steps-this-run", type=int, default=None)
    p.add_argument("--image-size", type=int, nargs=2, default=(128, 64), metavar=("W", "H"))
    p.add_argument("--clip-length", type=int, default=2)
    p.add_argument("--lr", type=float, default=4e-4)
    p.add_argument("--checkpoint-every", type=int, default=50)
    p.add_argument("--model", default="{}", help="JSON object of GPOccConfig overrides")
    p.add_argument(
        "--class-weights",
        choices=["none", "enet"],
        default="enet",
        help="focal class weights (ENet, from the data)",
    )
    add_debug_flag(p)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")

    def body() -> None:
        weights = None
        if a.class_weights == "enet":
            weights = enet_class_weights(DriveClipDataset(a.data, 1, tuple(a.image_size)))
            logger.info("ENet class weights %s", weights)
        config = DriveTrainConfig(
            data_dir=a.data,
            out_dir=a.out,
            preset=a.preset,
            model=json.loads(a.model),
            image_size=tuple(a.image_size),
            clip_length=a.clip_length,
            total_steps=a.steps,
            max_steps_this_run=a.max_steps_this_run,
            lr=a.lr,
            checkpoint_every=a.checkpoint_every,
            loss=LossConfig(class_weights=weights),
        )
        print(f"wrote {train_drive(config)}")

    return run_cli(body, p, a.debug)


if __name__ == "__main__":
    raise SystemExit(main())
