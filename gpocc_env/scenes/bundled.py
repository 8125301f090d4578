"""The fixed scenes shipped in ``assets/scenes/`` for the demo and reproducible evaluation.

Each is a procedural scene from a seed outside every split's range (so none of them is a train /
val / test scene) and a room count, written by ``scripts/make_bundled_scenes.py``; regenerating
gives the same bytes (``tests/gpocc_env/scenes/test_bundled.py`` checks it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from assets import ASSETS_DIR, asset_path
from gpocc_env.scenes.io import load_scene, save_scene
from gpocc_env.scenes.procedural import GeneratorConfig, generate_scene
from gpocc_env.scenes.scene import SemanticScene

SCENES_DIR = ASSETS_DIR / "scenes"


@dataclass(frozen=True)
class BundledRecipe:
    """How a bundled scene is made: generator seed and forced room count."""

    name: str
    seed: int
    rooms: int
    description: str

    def config(self) -> GeneratorConfig:
        weights = tuple(1.0 if k == self.rooms else 0.0 for k in range(1, 5))
        return GeneratorConfig(room_count_weights=weights)  # type: ignore[arg-type]


RECIPES: tuple[BundledRecipe, ...] = (
    BundledRecipe("studio", 900_002, 1, "one furnished room: bed, sofa, TV, dining table, storage"),
    BundledRecipe("two_room", 900_101, 2, "living room and bedroom joined by a door"),
    BundledRecipe("apartment", 900_200, 3, "three rooms: living, bedroom and dining / office"),
    BundledRecipe("house", 900_300, 4, "four rooms around interior doors"),
)


def build_bundled_scene(recipe: BundledRecipe) -> SemanticScene:
    """Generate the scene of ``recipe`` (named after it)."""
    scene = generate_scene(recipe.seed, recipe.config())
    scene.name = recipe.name
    scene.metadata["bundled"] = {"name": recipe.name, "description": recipe.description}
    return scene


def write_bundled_scenes(out_dir: str | Path = SCENES_DIR) -> list[Path]:
    """Write every recipe's ``<name>.glb`` + ``<name>.json`` into ``out_dir``; returns the GLB paths."""
    out = []
    for recipe in RECIPES:
        glb, _ = save_scene(build_bundled_scene(recipe), Path(out_dir) / recipe.name)
        out.append(glb)
    return out


def list_bundled_scenes() -> list[str]:
    """Names of the scenes in ``assets/scenes/`` (sorted)."""
    if not SCENES_DIR.is_dir():
        return []
    return sorted(p.stem for p in SCENES_DIR.glob("*.json") if p.with_suffix(".glb").is_file())


def load_bundled_scene(name: str) -> SemanticScene:
    """Load a bundled scene by name (``"studio"``, ``"apartment"``, ...).

    Raises:
        ValueError: No such bundled scene; the message lists those there are.
    """
    names = list_bundled_scenes()
    if name not in names:
        raise ValueError(
            f"no bundled scene {name!r}; bundled scenes are {names} (see scripts/make_bundled_scenes.py)"
        )
    return load_scene(asset_path("scenes", f"{name}.json"))
