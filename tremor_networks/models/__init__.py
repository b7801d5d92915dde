"""Checkpoints shipped with the project (each with the JSON of the command that trained it).

A predictor's ``model_file`` may name one of them without a path; inside a TremorPredictor
FMU they travel in its resources with this package.
"""
from __future__ import annotations

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent


def shipped_models() -> list[str]:
    return sorted(p.stem for p in MODELS_DIR.glob("*.pt"))


def resolve_model(name_or_path: str) -> Path:
    """An existing checkpoint path, or the shipped checkpoint of that name (``.pt`` optional)."""
    path = Path(name_or_path)
    if path.exists():
        return path
    shipped = MODELS_DIR / (path.name if path.suffix == ".pt" else f"{path.name}.pt")
    if shipped.exists():
        return shipped
    raise FileNotFoundError(f"model_file {name_or_path!r} is neither a checkpoint file nor a shipped model "
                            f"({', '.join(shipped_models()) or 'none'})")
