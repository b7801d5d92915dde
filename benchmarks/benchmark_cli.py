"""What the benchmark scripts' command lines share: the description from the script's
docstring, ``--json``, and writing the results there (``from benchmark_cli import ...``
works as the scripts are run, ``python benchmarks/<name>.py``)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def benchmark_parser(doc: str) -> argparse.ArgumentParser:
    """A parser described by the script's docstring ``doc``, with ``--json PATH``."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="also write the results to this JSON file")
    return parser


def write_json(path: str | None, results: dict) -> None:
    """Write ``results`` to ``path`` as JSON (nothing without a path: ``--json`` not given)."""
    if path:
        Path(path).write_text(json.dumps(results, indent=1) + "\n")
