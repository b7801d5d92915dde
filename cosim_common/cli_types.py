"""argparse value types shared by the packages' command modules."""
from __future__ import annotations

import argparse


def positive(kind=float):
    """An argparse type: ``kind(text)`` that must be > 0."""
    def parse(text: str):
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value
    return parse
