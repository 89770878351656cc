"""Where the SB3 planners' models are: the shipped models' folder and a ``pretrained`` reference."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from envs.maps.files import overlaid

MODEL_DIR = Path(__file__).resolve().parents[2] / "results" / "models"

_PROVIDED: dict[str, Path] = {}


@contextmanager
def provided_models(files: Mapping[str, Path]) -> Iterator[None]:
    """Within the block, a ``pretrained`` reference in ``files`` names the file it maps to: the copy a task
    carried to a machine where the reference's own path need not exist."""
    with overlaid(_PROVIDED, files):
        yield


def pretrained_path(ref: str) -> Path:
    """A ``pretrained`` model: the path as given, else relative to the repository (``results/models/...``)."""
    if ref in _PROVIDED:
        return _PROVIDED[ref]
    path = Path(ref)
    if not path.is_absolute() and not path.exists() and (MODEL_DIR.parents[1] / path).exists():
        return MODEL_DIR.parents[1] / path
    return path


def shipped_model(planner: str, sensing: str | int) -> Path:
    """The shipped model of ``planner``: on an unknown map the one trained on beliefs
    (``NAME_E1_3uav_sensing1.zip``) when there is one, else the known-map model."""
    if sensing != "known":
        belief = MODEL_DIR / f"{planner}_E1_3uav_sensing1.zip"
        if belief.exists():
            return belief
    return MODEL_DIR / f"{planner}_E1_3uav.zip"
