"""The import floors: ``tools/check_layers.py`` on this repository finds no upward import and
no cycle; on a small tree written here it finds exactly the wrong imports planted in it."""
import importlib.util
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _checker():
    spec = importlib.util.spec_from_file_location("check_layers", ROOT / "tools" / "check_layers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)   # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_repository_keeps_its_floors_and_has_no_cycle():
    problems, _ = _checker().check(ROOT)
    assert problems == []


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))


def test_an_upward_import_a_master_reaching_a_component_and_a_cycle_are_each_named(tmp_path):
    _write(tmp_path, {
        "pyproject.toml": """
            [tool.tremor-cosim.layers]
            order = ["base", "components", "generic master", "application"]
            only_base = ["generic master"]
            [tool.tremor-cosim.layers.modules]
            base = ["common"]
            components = ["plant", "ctrl"]
            "generic master" = ["master"]
            application = ["app"]
            """,
        "common/__init__.py": "",
        "plant/__init__.py": "",
        "plant/core.py": "def f():\n    from app.cli import main\n",       # upward, inside a function
        "ctrl/__init__.py": "from ctrl import law\n",
        "ctrl/law.py": "import ctrl.gains\n",
        "ctrl/gains.py": "from ctrl.law import K\n",                         # ctrl.law <-> ctrl.gains
        "master/__init__.py": "from plant.core import f\n",                  # the master reaching a component
        "app/__init__.py": "",
        "app/cli.py": "import master\nimport plant.core\n",
    })
    problems, packages = _checker().check(tmp_path)
    assert problems == [
        "master/__init__.py:1: master (generic master) imports plant.core (components): the generic master may "
        "import only its own floor and base",
        "plant/core.py:2: plant.core (components) imports app.cli (application): imports must point down the "
        "floors application -> generic master -> components -> base",
        "import cycle between modules: app.cli <-> master <-> plant.core",   # through the upward import
        "import cycle between modules: ctrl.gains <-> ctrl.law",
        "import cycle between packages: app <-> master <-> plant",
    ]
    assert packages["app"] == {"master", "plant"}


def test_a_forbidden_arrow_between_floors_that_allow_it_is_named(tmp_path):
    _write(tmp_path, {
        "pyproject.toml": """
            [tool.tremor-cosim.layers]
            order = ["base", "components", "offline tools"]
            [tool.tremor-cosim.layers.modules]
            base = ["common"]
            components = ["plant"]
            "offline tools" = ["data"]
            [tool.tremor-cosim.layers.forbidden]
            data = ["plant"]
            """,
        "common/__init__.py": "",
        "plant/__init__.py": "",
        "plant/sim.py": "import common\n",
        "data/__init__.py": "",
        "data/synthetic.py": "import common\n\ndef hand():\n    from plant.sim import step\n",
    })
    problems, _ = _checker().check(tmp_path)
    assert problems == ["data/synthetic.py:4: data.synthetic imports plant.sim: data may not import plant "
                        "(pyproject.toml, [tool.tremor-cosim.layers.forbidden])"]


def test_an_installed_package_on_no_floor_is_named(tmp_path):
    _write(tmp_path, {
        "pyproject.toml": """
            [tool.setuptools]
            packages = ["common", "common.sub", "extra"]
            [tool.tremor-cosim.layers]
            order = ["base"]
            [tool.tremor-cosim.layers.modules]
            base = ["common"]
            """,
        "common/__init__.py": "",
        "common/sub/__init__.py": "",
        "extra/__init__.py": "import common\n",
    })
    problems, _ = _checker().check(tmp_path)
    assert problems == ["extra: installed but on no floor (add it to [tool.tremor-cosim.layers])"]
