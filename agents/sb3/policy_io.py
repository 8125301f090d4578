"""Save and load SB3 policies as weights plus JSON, so that loading a policy file cannot run code.

An SB3 ``model.zip`` keeps its ``data`` (spaces, schedules, policy class, ...) as cloudpickled
objects: loading one runs whatever code its author put there. This package therefore ships a
policy as two files side by side:

- ``<name>.pt``: ``{"format": "gpocc-env/sb3-policy", "format_version": 1, "state_dict": {...},
  "optimizer": {...}}`` written with ``torch.save`` and read with ``torch.load(weights_only=True)``
  (tensors and plain containers only);
- ``<name>.json``: the algorithm, the policy class alias, the observation and action spaces, the
  policy's constructor arguments (:class:`~agents.sb3.features.FeaturesConfig`, ``net_arch``) and
  the step counter.

:func:`load_policy` rebuilds the policy from the JSON and loads the weights (evaluation);
:func:`load_policy_into` loads them into a freshly built algorithm (resuming training). SB3 zips
load only through :func:`load_sb3_zip` with ``trust_pickle=True`` (``--trust-pickle`` on the CLIs).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.sb3.algorithms import algorithm_class
from agents.sb3.features import ExploreFeaturesExtractor, FeaturesConfig
from gpocc_env.core.files import atomic_path, atomic_write_text

logger = logging.getLogger(__name__)

POLICY_FORMAT = "gpocc-env/sb3-policy"
POLICY_FORMAT_VERSION = 1
POLICY_FILE = "policy.pt"
POLICY_ALIAS = "MultiInputPolicy"


class PolicyFileError(ValueError):
    """A file that is not a policy of this package, or one that is refused (an untrusted SB3 zip)."""


def config_path_for(path: str | Path) -> Path:
    """The JSON beside a policy's weights (``policy.pt`` -> ``policy.json``)."""
    return Path(path).with_suffix(".json")


# --- spaces as JSON -----------------------------------------------------------------------------


def _bound(a: np.ndarray) -> float | int | list:
    flat = a.reshape(-1)
    return flat[0].item() if flat.size and np.all(flat == flat[0]) else a.tolist()


def space_to_json(space: gym.Space) -> dict[str, Any]:
    """A JSON-able description of a ``Dict`` / ``Box`` / ``Discrete`` space (:func:`space_from_json` inverts it)."""
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "spaces": {k: space_to_json(s) for k, s in space.spaces.items()}}
    if isinstance(space, gym.spaces.Box):
        return {
            "type": "Box",
            "shape": list(space.shape),
            "dtype": str(space.dtype),
            "low": _bound(space.low),
            "high": _bound(space.high),
        }
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    raise PolicyFileError(f"cannot describe a {type(space).__name__} space in a policy file")


def space_from_json(data: dict[str, Any]) -> gym.Space:
    kind = data.get("type")
    if kind == "Dict":
        return gym.spaces.Dict({k: space_from_json(v) for k, v in data["spaces"].items()})
    if kind == "Box":
        dtype = np.dtype(data["dtype"])
        shape = tuple(int(s) for s in data["shape"])
        low = np.broadcast_to(np.asarray(data["low"], dtype=dtype), shape)
        high = np.broadcast_to(np.asarray(data["high"], dtype=dtype), shape)
        return gym.spaces.Box(low, high, shape, dtype)
    if kind == "Discrete":
        return gym.spaces.Discrete(int(data["n"]), start=int(data.get("start", 0)))
    raise PolicyFileError(f"unknown space type {kind!r} in a policy file")


# --- policy constructor arguments ----------------------------------------------------------------


def _policy_kwargs_to_json(kwargs: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key == "features_extractor_class":
            if value is not ExploreFeaturesExtractor:
                raise PolicyFileError(
                    f"save_policy: only policies with ExploreFeaturesExtractor can be saved as weights, "
                    f"got {value!r}"
                )
        elif key == "features_extractor_kwargs":
            config = (value or {}).get("config") or FeaturesConfig()
            out["features"] = config.to_dict()
        else:
            try:
                json.dumps(value)
            except TypeError as exc:
                raise PolicyFileError(f"save_policy: policy_kwargs[{key!r}] is not JSON ({exc})") from exc
            out[key] = value
    return out


def _policy_kwargs_from_json(data: dict[str, Any]) -> dict[str, Any]:
    kwargs = {k: v for k, v in data.items() if k != "features"}
    kwargs["features_extractor_class"] = ExploreFeaturesExtractor
    kwargs["features_extractor_kwargs"] = {"config": FeaturesConfig.from_dict(data.get("features") or {})}
    return kwargs


# --- save / load ----------------------------------------------------------------------------------


def save_policy(model: Any, path: str | Path) -> Path:
    """Write ``model``'s policy as ``path`` (weights) and ``path`` with ``.json`` (config), atomically each.

    Args:
        model: A stable-baselines3 algorithm whose policy is ``MultiInputPolicy`` with
            :class:`ExploreFeaturesExtractor` (what :func:`agents.sb3.train.train_policy` builds).
        path: The weights file (conventionally ``policy.pt``).
    """
    path = Path(path)
    config = {
        "format": POLICY_FORMAT,
        "format_version": POLICY_FORMAT_VERSION,
        "algo": type(model).__name__,
        "policy": POLICY_ALIAS,
        "num_timesteps": int(model.num_timesteps),
        "observation_space": space_to_json(model.observation_space),
        "action_space": space_to_json(model.action_space),
        "policy_kwargs": _policy_kwargs_to_json(dict(model.policy_kwargs)),
        "use_sde": bool(getattr(model, "use_sde", False)),
    }
    optimizer = getattr(model.policy, "optimizer", None)
    payload = {
        "format": POLICY_FORMAT,
        "format_version": POLICY_FORMAT_VERSION,
        "state_dict": {k: v.detach().cpu() for k, v in model.policy.state_dict().items()},
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    atomic_write_text(config_path_for(path), json.dumps(config, indent=1) + "\n")
    return path


def read_policy_files(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(config, payload)`` of the policy at ``path``, checked; the weights are read weights-only.

    Raises:
        FileNotFoundError: ``path`` or its JSON is missing.
        PolicyFileError: Not a policy of this package (or not a file it trusts), or another format version.
    """
    path = Path(path)
    if path.suffix.lower() == ".zip":
        raise untrusted_zip_error(path)
    cfg_path = config_path_for(path)
    for p in (path, cfg_path):
        if not p.is_file():
            raise FileNotFoundError(f"policy file {p} does not exist (a policy is <name>.pt + <name>.json)")
    try:
        config = json.loads(cfg_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise PolicyFileError(f"{cfg_path} is not readable JSON ({exc})") from exc
    if not isinstance(config, dict) or config.get("format") != POLICY_FORMAT:
        raise PolicyFileError(f"{cfg_path} is not a gpocc-env policy config (no 'format': {POLICY_FORMAT!r})")
    if config.get("format_version") != POLICY_FORMAT_VERSION:
        raise PolicyFileError(
            f"{cfg_path}: policy format version {config.get('format_version')!r} is not supported "
            f"(this code reads version {POLICY_FORMAT_VERSION})"
        )
    if path.stat().st_size == 0:
        raise PolicyFileError(f"{path} is empty (a truncated or unfinished write); save the policy again")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling refused or a damaged file: either way not ours to trust
        raise PolicyFileError(
            f"{path} is not a gpocc-env policy file, or holds objects other than tensors and plain values, "
            f"which are not loaded ({type(exc).__name__})"
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != POLICY_FORMAT or "state_dict" not in payload:
        raise PolicyFileError(f"{path} is not a gpocc-env policy file (no 'format': {POLICY_FORMAT!r})")
    return config, payload


def untrusted_zip_error(path: Path) -> PolicyFileError:
    sibling = path.with_name(POLICY_FILE)
    hint = f"; its run's weights-only policy is {sibling}" if config_path_for(sibling).is_file() else ""
    return PolicyFileError(
        f"{path} is an SB3 zip, whose pickled 'data' can run code when loaded: refused. Load it only if "
        f"you trust its source, with --trust-pickle (trust_pickle=True), or load a weights-only "
        f"policy.pt{hint}"
    )


def _algo_and_policy_class(config: dict[str, Any]) -> tuple[type, type]:
    algo = algorithm_class(str(config.get("algo")))
    alias = config.get("policy", POLICY_ALIAS)
    aliases = getattr(algo, "policy_aliases", {})
    if alias not in aliases:
        raise PolicyFileError(f"{algo.__name__} has no policy {alias!r} (has {sorted(aliases)})")
    return algo, aliases[alias]


def load_policy(path: str | Path, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """The policy saved at ``path`` (an SB3 ``BasePolicy``, eval mode; ``.predict`` acts) and its config."""
    config, payload = read_policy_files(path)
    _, policy_class = _algo_and_policy_class(config)
    kwargs = _policy_kwargs_from_json(config.get("policy_kwargs") or {})
    if config.get("use_sde"):
        kwargs["use_sde"] = True
    policy = policy_class(
        space_from_json(config["observation_space"]),
        space_from_json(config["action_space"]),
        lambda _: 0.0,  # no training here: the optimizer's learning rate is never used
        **kwargs,
    )
    _load_state(policy, payload["state_dict"], path)
    policy.to(device)
    policy.set_training_mode(False)
    return policy, config


def load_policy_into(model: Any, path: str | Path) -> dict[str, Any]:
    """Load the policy saved at ``path`` into ``model`` (built with the same spaces); returns its config.

    The weights, the optimizer state and the step counter continue; the algorithm's hyper-parameters
    are ``model``'s own.

    Raises:
        PolicyFileError: Another algorithm, other spaces, or weights that do not fit.
    """
    config, payload = read_policy_files(path)
    if config.get("algo") != type(model).__name__:
        raise PolicyFileError(f"{path} holds a {config.get('algo')} policy, not a {type(model).__name__} one")
    saved = space_from_json(config["observation_space"])
    if saved != model.observation_space:
        raise PolicyFileError(
            f"{path}: the policy was trained on observations {saved}, this env gives {model.observation_space}"
        )
    _load_state(model.policy, payload["state_dict"], path)
    optimizer = getattr(model.policy, "optimizer", None)
    if optimizer is not None and payload.get("optimizer") is not None:
        optimizer.load_state_dict(payload["optimizer"])
    model.num_timesteps = int(config.get("num_timesteps", 0))
    return config


def _load_state(policy: torch.nn.Module, state: dict[str, torch.Tensor], path: str | Path) -> None:
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise PolicyFileError(f"{path}: weights do not fit the policy its config builds ({exc})") from exc


def load_sb3_zip(algo: type, path: str | Path, trust_pickle: bool = False, **kwargs: Any) -> Any:
    """``algo.load(path, **kwargs)``, refused unless ``trust_pickle`` (the zip's pickles run code)."""
    path = Path(path)
    if not trust_pickle:
        raise untrusted_zip_error(path)
    logger.warning("loading %s with its pickled data: trusted on request (--trust-pickle)", path)
    return algo.load(str(path), **kwargs)
