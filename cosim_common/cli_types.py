"""argparse value types shared by the packages' command modules."""
from __future__ import annotations

import argparse
import tomllib
from typing import Any


def positive(kind=float):
    """An argparse type: ``kind(text)`` that must be > 0."""
    def parse(text: str):
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value
    return parse


def parse_override(text: str) -> tuple[str, Any]:
    """``"plant.q0_fe=0.2"`` -> ``("plant.q0_fe", 0.2)``: the value is read as TOML
    (numbers, true/false, quoted strings), else taken as a bare string."""
    if "=" not in text:
        raise ValueError(f"--set expects NAME=VALUE (e.g. plant.hand_preset=p95_male), got {text!r}")
    key, raw = (part.strip() for part in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value
