"""The import rules, checked on the code's own imports (function-local ones included):
pegbot -> planning, perception, robot_io -> models; the middle three never import each
other; robot_io's hardware path never imports the simulator; the station interface
imports no backend; no cycle among the modules' top-level imports; and within pegbot/,
commands -> runs -> stations -> mission -> (recording sinks, preview) -> its base, with no
cycle even through a function-local import."""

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

# within pegbot/: a module imports only modules of its own rank or lower (function-local
# imports included); every module of pegbot/ has a rank
PEGBOT_RANKS = {
    5: ("pegbot.cli", "pegbot.__main__", "pegbot.commands"),
    4: ("pegbot.runs", "pegbot.evaluation", "pegbot.demo", "pegbot.design"),
    3: ("pegbot.stations",),
    2: ("pegbot.mission", "pegbot.calibration", "pegbot.jog", "pegbot.drive"),
    1: ("pegbot.recording", "pegbot.preview"),
    0: ("pegbot.exceptions", "pegbot.arm_motion", "pegbot.arm_state", "pegbot.interrupts")
    + ("pegbot.blas_threads", "pegbot.runlog", "pegbot.provenance", "pegbot.logs"),
}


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


def cycles(files: list[Path], root: Path = ROOT, local: bool = False) -> list[list[str]]:
    """Cycles among the modules' top-level imports (what runs when a module is imported;
    with `local`, function-local imports too)."""
    names = {module_name(p, root): p for p in files}
    graph = {}
    for name, path in names.items():
        deps = set()
        for _, target in imports(path, name, top_level_only=not local):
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


def pegbot_rank(module: str) -> int | None:
    """The rank of a module of pegbot/ (PEGBOT_RANKS; the package itself 0), None if unranked."""
    if module == "pegbot":
        return 0
    for rank, prefixes in PEGBOT_RANKS.items():
        if any(_within(module, p) for p in prefixes):
            return rank
    return None


def pegbot_violations(files: list[Path], root: Path = ROOT) -> list[str]:
    """Every import inside pegbot/ of a higher rank, and every unranked module."""
    mods = {module_name(p, root): p for p in files if layer(module_name(p, root)) == "pegbot"}
    found = []
    for module, path in mods.items():
        here = pegbot_rank(module)
        if here is None:
            found.append(f"{path.relative_to(root)}: {module} has no rank in PEGBOT_RANKS")
            continue
        for line, target in imports(path, module):
            while target and target not in mods:
                target = target.rpartition(".")[0]
            there = pegbot_rank(target) if target else None
            if there is not None and there > here:
                found.append(
                    f"{path.relative_to(root)}:{line}: {module} (rank {here}) imports {target} (rank {there})"
                )
    return list(dict.fromkeys(found))


def test_the_code_keeps_the_import_rules():
    files = source_files()
    assert len(files) > 50
    assert violations(files) == []


def test_no_import_cycle():
    assert cycles(source_files()) == []


def test_pegbot_keeps_its_ranks():
    assert pegbot_violations(source_files()) == []


def test_pegbot_has_no_cycle_even_through_a_local_import():
    files = [p for p in source_files() if p.relative_to(ROOT).parts[0] == "pegbot"]
    assert cycles(files, local=True) == []


@pytest.mark.parametrize(
    ("path", "source", "found"),
    [
        ("pegbot/mission/bad.py", "def f():\n    from pegbot.stations import open_station\n", "rank 3"),
        ("pegbot/recording/bad.py", "from pegbot.mission import Mission\n", "rank 2"),
        ("pegbot/unranked.py", "", "has no rank"),
    ],
)
def test_a_broken_pegbot_rank_is_found(tmp_path, path, source, found):
    for folder in PACKAGES:
        (tmp_path / folder).mkdir()
    for sub in ("mission", "recording"):
        (tmp_path / "pegbot" / sub).mkdir()
        (tmp_path / "pegbot" / sub / "__init__.py").write_text("")
    (tmp_path / "pegbot/stations.py").write_text("")
    (tmp_path / path).write_text(source)
    problems = pegbot_violations(source_files(tmp_path), tmp_path)
    assert len(problems) == 1 and found in problems[0], problems


def test_a_local_import_cycle_is_found(tmp_path):
    for folder in PACKAGES:
        (tmp_path / folder).mkdir()
    (tmp_path / "pegbot/a.py").write_text("def f():\n    from pegbot import b\n")
    (tmp_path / "pegbot/b.py").write_text("import pegbot.a\n")
    files = source_files(tmp_path)
    assert cycles(files, tmp_path) == []
    assert cycles(files, tmp_path, local=True) == [["pegbot.a", "pegbot.b", "pegbot.a"]]


@pytest.mark.parametrize(
    ("path", "source", "rule"),
    [
        ("planning/bad.py", "from pegbot.perception.target import TargetDetector\n", "planning may import"),
        ("perception/bad.py", "def f():\n    import pegbot.robot_io.station\n", "perception may import"),
        ("models/bad.py", "from pegbot.planning import kinematics\n", "models may import"),
        ("robot_io/bad.py", "from pegbot.mission import Mission\n", "robot_io may import"),
        ("robot_io/hardware/bad.py", "from pegbot.robot_io.sim.simulated import SimulatedStation\n", "never"),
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
    (tmp_path / "robot_io/sim/simulated.py").write_text("")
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
