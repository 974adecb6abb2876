"""The floor plan of docs/design.md, checked from the imports themselves (function-level ones included).

Ground: src.core, src.geometry, src.data, src.masks. Lower: envs, policies, priors, segmentation, which
import only the ground (and themselves). Roof: src.rl, src.stages, src.evaluation, src.baselines, the API
(src.api, re-exported by src/__init__.py) and the entry points, which may import anything below. No
import climbs, and no modules import each other in a cycle."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("src", "envs", "policies", "priors", "segmentation")
GROUND = ("core", "geometry", "data", "masks")
ROOF = ("rl", "stages", "evaluation", "baselines", "api", "train", "evaluate", "segment")
LEVEL = {"ground": 0, "lower": 1, "roof": 2}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def imported(path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules `path` imports, at any depth of its code."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return {n for n in names if n in modules}


def floor(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "src":
        return "lower"
    if len(parts) == 1:
        return "roof"                   # src/__init__.py: the API's front door (src/api.py), imported lazily
    if parts[1] in GROUND:
        return "ground"
    assert parts[1] in ROOF, f"{module}: a src/ package the floor plan does not name (tests/test_layers.py)"
    return "roof"


def import_graph() -> dict[str, set[str]]:
    modules = project_modules()
    return {m: imported(p, modules) for m, p in modules.items()}


def climbing_imports(graph: dict[str, set[str]]) -> list[str]:
    """Imports that go up a floor, or from one lower package into another."""
    out = []
    for module, targets in graph.items():
        for target in targets:
            here, there = floor(module), floor(target)
            other_lower = here == there == "lower" and target.split(".")[0] != module.split(".")[0]
            if LEVEL[there] > LEVEL[here] or other_lower:
                out.append(f"{module} ({here}) imports {target} ({there})")
    return sorted(out)


def import_cycles(graph: dict[str, set[str]]) -> list[str]:
    """Each cycle found by a depth-first walk, as `a -> b -> a`."""
    state: dict[str, int] = {}          # 1: on the current path, 2: done
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph.get(module, ())):
            if state.get(target) == 1:
                cycles.append(" -> ".join(path[path.index(target):] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    return cycles


def test_no_import_climbs_a_floor():
    assert not (found := climbing_imports(import_graph())), "\n".join(found)


def test_no_import_cycles():
    assert not (found := import_cycles(import_graph())), "\n".join(found)


def test_the_checks_catch_a_climbing_import_and_a_cycle():
    graph = {"src.core.errors": {"src.rl.trainer"}, "envs.build": {"priors.service", "src.core.errors"},
             "src.rl.trainer": {"src.rl.collection"}, "src.rl.collection": {"src.rl.trainer"},
             "priors.service": set()}
    assert climbing_imports(graph) == ["envs.build (lower) imports priors.service (lower)",
                                       "src.core.errors (ground) imports src.rl.trainer (roof)"]
    assert import_cycles(graph) == ["src.rl.trainer -> src.rl.collection -> src.rl.trainer"]
    source = ROOT / "src" / "rl" / "trainer.py"
    assert "src.rl.reward" in imported(source, project_modules())     # function-level and from-imports are read
