"""The paper's ablation models cut from a trained GPOcc++: the same weights without the modules they lack.

``cut_to_ablation(model, "gpocc")`` drops the fusion and the offset head (the paper's GPOcc);
``"gpocc_no_ray_sampling"`` also keeps one anchor per ray (K = 1, the surface anchor: row 0 of the
sampling-index embedding, ``delta = 0`` in sec:ray). Every other weight is copied, so the models of
an ablation start from one function: :meth:`GPOccModel.warm_start` of a GPOcc++ from the cut GPOcc
begins exactly where the cut does (its fusion and offsets start as identities), and training each
for the same frames compares the modules at an equal budget (``benchmarks/results/perception.md``,
"Seventeenth session"). The cut alone is not a trained ablation: the heads of a GPOcc++ read fused
features.
"""

from __future__ import annotations

from typing import Literal

from perception.models.config import GPOccConfig
from perception.models.gpocc import GPOccModel

AblationName = Literal["gpocc", "gpocc_no_ray_sampling"]
ABLATIONS: tuple[str, ...] = ("gpocc", "gpocc_no_ray_sampling")


def cut_to_ablation(model: GPOccModel, name: AblationName | str) -> GPOccModel:
    """A new model of the ablation ``name`` holding ``model``'s weights (fusion and offsets dropped).

    Args:
        model: A trained model with any optional modules (fusion, offsets, geometry features).
        name: ``"gpocc"`` or ``"gpocc_no_ray_sampling"``.

    Returns:
        The cut model, in eval mode, on the CPU.

    Raises:
        ValueError: an unknown ``name``, or a source that already has one anchor per ray for K = 1.
    """
    if name not in ABLATIONS:
        raise ValueError(f"cut_to_ablation: unknown ablation {name!r}; known: {ABLATIONS}")
    config = model.config.replace(fusion=GPOccConfig().fusion, offsets=False)
    if name == "gpocc_no_ray_sampling":
        config = config.replace(num_anchors=1)
    out = GPOccModel(config)
    source = model.state_dict()
    state = {}
    for key, target in out.state_dict().items():
        weight = source[key]
        if key == "sampler.embedding" and name == "gpocc_no_ray_sampling":
            weight = weight[:1]  # the surface anchor's index (delta = 0)
        if weight.shape != target.shape:
            raise ValueError(
                f"cut_to_ablation: {key} has shape {tuple(weight.shape)}, the cut needs {tuple(target.shape)}"
            )
        state[key] = weight.detach().cpu().clone()
    out.load_state_dict(state)
    return out.eval()
