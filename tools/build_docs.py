"""Build the API documentation from the docstrings: ``python tools/build_docs.py [OUT]``.

Runs pdoc over every top-level package the distribution ships (``[tool.setuptools]
packages`` in ``pyproject.toml``) and writes HTML to ``OUT`` (default ``docs/api``, not
committed). Fails on a module that cannot be imported.
"""
from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def packages(root: Path = ROOT) -> list[str]:
    listed = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    return [p for p in listed if "." not in p]


def build(out: Path, root: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pdoc", "--docformat", "google", "-o", str(out), *packages(root)],
                          cwd=root, capture_output=True, text=True)


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "api"
    result = build(out)
    sys.stdout.write(result.stdout)
    sys.stderr.write(result.stderr)
    if result.returncode == 0:
        print(f"API documentation in {out}")
    return result.returncode


if __name__ == "__main__":
    sys.exit(main())
