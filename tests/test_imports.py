"""The package's import structure: no circles, and the hardware side runs
without the simulator.

The graph is read from the source (ast), not by importing: an edge A -> B
for every ``import bruce_drake.B`` / ``from bruce_drake.B import x`` in A
(``x`` itself when it is a module), relative imports resolved.
"""

import ast
import subprocess
import sys
from pathlib import Path

import bruce_drake

PACKAGE = Path(bruce_drake.__file__).parent

# Function-level imports that close a circle, each in a module whose owner is
# removing it; delete an entry with its import. The test fails if one is gone
# (so the list only shrinks) or if any other circle appears.
KNOWN_FUNCTION_LEVEL: set[tuple[str, str]] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, modules, module_level_only: bool) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if module_level_only else list(ast.walk(tree))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            targets.add(source)
            targets.update(f"{source}.{alias.name}" for alias in node.names)
    return {t for t in targets if t in modules and t != name}


def _graph(module_level_only: bool) -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules, module_level_only) for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a path [a, b, ..., a], or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node, path):
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt, path)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node, [])
            if found:
                return found
    return None


def test_the_cycle_finder_finds_cycles():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_the_package():
    graph = _graph(module_level_only=False)
    assert "bruce_drake.systems.sim_config" in graph["bruce_drake.systems.sim_bruce"]
    assert "bruce_drake.hardware.lcmtypes.bruce_lcm" in graph["bruce_drake.hardware.lcmtypes"]  # relative


def test_module_level_imports_have_no_cycle():
    assert _cycle(_graph(module_level_only=True)) is None


def test_function_level_imports_close_no_other_cycle():
    graph = _graph(module_level_only=False)
    for a, b in KNOWN_FUNCTION_LEVEL:
        assert b in graph[a], f"{a} no longer imports {b}: remove it from KNOWN_FUNCTION_LEVEL"
        graph[a] = graph[a] - {b}
    assert _cycle(graph) is None


def test_hardware_modules_do_not_load_the_simulator():
    """Every hardware module but the emulator, imported and the driver opened
    (its limits resolved from the robot parameters), in a fresh interpreter."""
    modules = sorted(m for m in _modules() if m.startswith("bruce_drake.hardware") and m != "bruce_drake.hardware.emulator")
    assert "bruce_drake.hardware.driver" in modules and "bruce_drake.hardware.config" in modules
    code = "\n".join([
        "import importlib, sys",
        *(f"importlib.import_module({m!r})" for m in modules),
        "from bruce_drake.hardware.bruce_hardware import open_driver",
        "from bruce_drake.hardware.config import CanBus, Hardware",
        "driver, emulator = open_driver(Hardware(buses=[CanBus(interface='virtual', channel='no_simulator')]))",
        "assert emulator is None",
        "driver.transport.close()",
        "loaded = [m for m in ('bruce_drake.systems.sim_bruce', 'bruce_drake.config', 'bruce_drake.station')"
        " if m in sys.modules]",
        "print(','.join(loaded))",
    ])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""
