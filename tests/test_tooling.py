"""The linter (ruff, configured in pyproject.toml) finds nothing, and the API documentation
builds from the docstrings (pdoc, ``tools/build_docs.py``)."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_the_linter_finds_nothing():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", str(ROOT)], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.slow
def test_the_api_documentation_builds_from_the_docstrings(tmp_path):
    spec = importlib.util.spec_from_file_location("build_docs", ROOT / "tools" / "build_docs.py")
    build_docs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_docs)
    result = build_docs.build(tmp_path)
    assert result.returncode == 0, result.stderr
    page = (tmp_path / "orchestrator" / "scenario.html").read_text()
    assert "load_scenario" in page and "Catalogue" in page
    assert {p.stem for p in tmp_path.glob("*.html")} >= {"index", *build_docs.packages()}
