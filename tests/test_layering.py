"""The import rules, checked on the code's own imports (function-local ones included):
pegbot -> planning, perception, robot_io -> models; the middle three never import each
other; robot_io's hardware path never imports the simulator; the station interface
imports no backend; and no cycle among the modules' top-level imports."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder -> the name it installs under
PACKAGES = {
    "models": "pegbot.models",
    "planning": "pegbot.planning",
    "perception": "pegbot.perception",
    "robot_io": "pegbot.robot_io",
    "pegbot": "pegbot",
}
# a layer -> the layers it may import (itself included)
ALLOWED = {
    "models": {"models"},
    "planning": {"planning", "models"},
    "perception": {"perception", "models"},
    "robot_io": {"robot_io", "models"},
    "pegbot": {"pegbot", "planning", "perception", "robot_io", "models"},
}
# within robot_io: a module under the first prefix never imports one under the second
ROBOT_IO_FORBIDDEN = [
    ("pegbot.robot_io.hardware", "pegbot.robot_io.sim"),
    ("pegbot.robot_io.hardware", "pegbot.robot_io.firmware_loop"),
    ("pegbot.robot_io.station", "pegbot.robot_io.hardware"),
    ("pegbot.robot_io.station", "pegbot.robot_io.sim"),
    ("pegbot.robot_io.station", "pegbot.robot_io.firmware_loop"),
]


def module_name(path: Path, root: Path = ROOT) -> str:
    """The installed name of a source file (models/plant.py -> pegbot.models.plant)."""
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    base = PACKAGES[parts[0]].split(".")
    rest = parts[1:]
    if rest and rest[-1] == "__init__":
        rest = rest[:-1]
    return ".".join(base + rest)


def layer(module: str) -> str | None:
    """The layer of an installed module name, None for a module outside the project."""
    parts = module.split(".")
    if parts[0] != "pegbot":
        return None
    if len(parts) > 1 and parts[1] in ("models", "planning", "perception", "robot_io"):
        return parts[1]
    return "pegbot"


def imports(path: Path, module: str, top_level_only: bool = False) -> list[tuple[int, str]]:
    """(line, imported module) for every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if top_level_only else ast.walk(tree)
    out = []
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in nodes:
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
            # `from pegbot.robot_io import sim` imports the module pegbot.robot_io.sim
            out += [(node.lineno, f"{target}.{a.name}") for a in node.names]
    return out


def source_files(root: Path = ROOT) -> list[Path]:
    return sorted(p for folder in PACKAGES for p in (root / folder).rglob("*.py"))


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def violations(files: list[Path], root: Path = ROOT) -> list[str]:
    """Every import that breaks a rule, as 'file:line: module imports target (why)'."""
    known = {module_name(p, root) for p in files}
    found = []
    for path in files:
        module = module_name(path, root)
        here = layer(module)
        for line, target in imports(path, module):
            there = layer(target)
            if there is None or (target not in known and target.rsplit(".", 1)[0] not in known):
                continue
            where = f"{path.relative_to(root)}:{line}: {module} imports {target}"
            if there not in ALLOWED[here]:
                found.append(f"{where} ({here} may import only {sorted(ALLOWED[here])})")
            for a, b in ROBOT_IO_FORBIDDEN:
                if (module == a or module.startswith(a + ".")) and (
                    target == b or target.startswith(b + ".")
                ):
                    found.append(f"{where} ({a} never imports {b})")
    return found


def cycles(files: list[Path], root: Path = ROOT) -> list[list[str]]:
    """Cycles among the modules' top-level imports (what runs when a module is imported)."""
    names = {module_name(p, root): p for p in files}
    graph = {}
    for name, path in names.items():
        deps = set()
        for _, target in imports(path, name, top_level_only=True):
            while target and target not in names:
                target = target.rpartition(".")[0]
            if target and target != name and not name.startswith(target + "."):
                deps.add(target)
        graph[name] = deps
    found, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = "open"
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                found.append(stack[stack.index(dep) :] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_the_code_keeps_the_import_rules():
    files = source_files()
    assert len(files) > 50
    assert violations(files) == []


def test_no_import_cycle():
    assert cycles(source_files()) == []


@pytest.mark.parametrize(
    ("path", "source", "rule"),
    [
        ("planning/bad.py", "from pegbot.perception.target import TargetDetector\n", "planning may import"),
        ("perception/bad.py", "def f():\n    import pegbot.robot_io.station\n", "perception may import"),
        ("models/bad.py", "from pegbot.planning import kinematics\n", "models may import"),
        ("robot_io/bad.py", "from pegbot.mission import Mission\n", "robot_io may import"),
        ("robot_io/hardware/bad.py", "from pegbot.robot_io.sim.station import SimulatedStation\n", "never"),
        ("robot_io/hardware/bad.py", "from ..sim import render\n", "never imports pegbot.robot_io.sim"),
    ],
)
def test_a_broken_rule_is_found(tmp_path, path, source, rule):
    for folder in PACKAGES:
        (tmp_path / folder).mkdir()
    for target in (
        "perception/target.py",
        "robot_io/station.py",
        "planning/kinematics.py",
        "pegbot/mission.py",
    ):
        (tmp_path / target).write_text("")
    (tmp_path / "robot_io/sim").mkdir()
    (tmp_path / "robot_io/sim/__init__.py").write_text("")
    (tmp_path / "robot_io/sim/station.py").write_text("")
    (tmp_path / "robot_io/sim/render.py").write_text("")
    (tmp_path / "robot_io/hardware").mkdir()
    (tmp_path / path).write_text(source)
    found = violations(source_files(tmp_path), tmp_path)
    assert len(found) >= 1 and rule in found[0], found


def test_a_cycle_is_found(tmp_path):
    for folder in PACKAGES:
        (tmp_path / folder).mkdir()
    (tmp_path / "models/a.py").write_text("from pegbot.models import b\n")
    (tmp_path / "models/b.py").write_text("import pegbot.models.a\n")
    assert cycles(source_files(tmp_path), tmp_path) == [
        ["pegbot.models.a", "pegbot.models.b", "pegbot.models.a"]
    ]
