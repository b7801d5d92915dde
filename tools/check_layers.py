"""Check the import floors of the repository: ``python tools/check_layers.py``.

The floors, lowest first, and the modules on each are ``[tool.tremor-cosim.layers]`` in
``pyproject.toml``: a module is on the floor of the longest name listed that is it or one
of its packages. Every import (at module level or inside a function) must point to the
importing module's own floor or one below; the floors named in ``only_base`` may import
nothing but the lowest floor (the generic master knows FMI, not the components), and no
module may import what ``[tool.tremor-cosim.layers.forbidden]`` names for it (or for a
package of it). The imports must also form no cycle, neither between modules nor between top-level packages.
Prints every problem and exits 1 if there is one; stdlib only, so it runs before any
install.
"""
from __future__ import annotations

import ast
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Import:
    source: str      # importing module
    target: str      # imported project module
    where: str       # path:line


def load_floors(root: Path = ROOT) -> tuple[list[str], dict[str, str], set[str], set[str]]:
    """The floor names (lowest first), module prefix -> floor, the floors that may import
    only the lowest one, and the installed top-level packages ([tool.setuptools] packages)."""
    tool = tomllib.loads((root / "pyproject.toml").read_text())["tool"]
    config = tool["tremor-cosim"]["layers"]
    order = list(config["order"])
    prefixes = {}
    for floor in order:
        for prefix in config["modules"][floor]:
            prefixes[prefix] = floor
    installed = {name.split(".")[0] for name in tool.get("setuptools", {}).get("packages", ())}
    return order, prefixes, set(config.get("only_base", ())), installed


def project_modules(root: Path, packages) -> dict[str, Path]:
    """Every module of the top-level ``packages``, by dotted name."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


def imports_of(name: str, path: Path, modules: dict[str, Path], root: Path) -> list[Import]:
    """The project modules ``name`` imports, with where (relative imports resolved)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            candidates = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            candidates = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        targets = set()
        for candidate in candidates:
            while candidate and candidate not in modules:
                candidate = candidate.rpartition(".")[0]
            if candidate and candidate != name:
                targets.add(candidate)
        found += [Import(name, target, f"{path.relative_to(root)}:{node.lineno}") for target in sorted(targets)]
    return found


def floor_of(module: str, prefixes: dict[str, str]) -> str | None:
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        floor = prefixes.get(".".join(parts[:n]))
        if floor is not None:
            return floor
    return None


def within(module: str, prefix: str) -> bool:
    """``module`` is ``prefix`` or one of its submodules."""
    return module == prefix or module.startswith(prefix + ".")


def load_forbidden(root: Path = ROOT) -> dict[str, list[str]]:
    """Module prefix -> the prefixes it may not import ([tool.tremor-cosim.layers.forbidden])."""
    layers = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["tremor-cosim"]["layers"]
    return {prefix: list(targets) for prefix, targets in layers.get("forbidden", {}).items()}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def check(root: Path = ROOT) -> tuple[list[str], dict[str, set[str]]]:
    """Every problem, and the import arrows between top-level packages."""
    order, prefixes, only_base, installed = load_floors(root)
    forbidden = load_forbidden(root)
    packages = sorted({prefix.split(".")[0] for prefix in prefixes})
    modules = project_modules(root, packages)
    # an installed package on no floor would otherwise escape the check unseen
    problems = [f"{p}: installed but on no floor (add it to [tool.tremor-cosim.layers])"
                for p in sorted(installed - set(packages))]
    problems += [f"{m}: on no floor (add it, or a package of it, to [tool.tremor-cosim.layers])"
                 for m in modules if floor_of(m, prefixes) is None]
    module_edges: dict[str, set[str]] = {m: set() for m in modules}
    package_edges: dict[str, set[str]] = {p: set() for p in packages}
    rank = {floor: i for i, floor in enumerate(order)}
    arrows = " -> ".join(reversed(order))
    for name, path in modules.items():
        for imp in imports_of(name, path, modules, root):
            module_edges[name].add(imp.target)
            if imp.target.split(".")[0] != name.split(".")[0]:
                package_edges[name.split(".")[0]].add(imp.target.split(".")[0])
            for prefix, targets in forbidden.items():
                for target in targets:
                    if within(name, prefix) and within(imp.target, target):
                        problems.append(f"{imp.where}: {name} imports {imp.target}: {prefix} may not import "
                                        f"{target} (pyproject.toml, [tool.tremor-cosim.layers.forbidden])")
            mine, theirs = floor_of(name, prefixes), floor_of(imp.target, prefixes)
            if mine is None or theirs is None:
                continue
            if rank[theirs] > rank[mine]:
                problems.append(f"{imp.where}: {name} ({mine}) imports {imp.target} ({theirs}): imports "
                                f"must point down the floors {arrows}")
            elif mine in only_base and theirs not in (mine, order[0]):
                problems.append(f"{imp.where}: {name} ({mine}) imports {imp.target} ({theirs}): the "
                                f"{mine} may import only its own floor and {order[0]}")
    for component in cycles(module_edges):
        problems.append("import cycle between modules: " + " <-> ".join(component))
    for component in cycles(package_edges):
        problems.append("import cycle between packages: " + " <-> ".join(component))
    return problems, package_edges


def main() -> int:
    problems, package_edges = check()
    if "--graph" in sys.argv:
        for package, targets in sorted(package_edges.items()):
            print(f"{package} -> {', '.join(sorted(targets)) or '(nothing)'}")
    for problem in problems:
        print(problem)
    if problems:
        print(f"{len(problems)} layering problem(s)", file=sys.stderr)
        return 1
    print("import floors: no upward import, no cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
