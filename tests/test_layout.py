"""The layout shows the architecture: no import cycle between the library's packages, the runtime
imports nothing of tools/, every rule runs the script of its own name, and the library takes its
settings from the config instead of keeping defaults of its own."""

import ast
import re
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path, package: str) -> list[str]:
    """Absolute names of the modules a file imports (relative imports resolved against package)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                out += [".".join(base + [node.module])] if node.module else [".".join(base + [a.name]) for a in node.names]
            else:
                out.append(node.module)
    return out


def _library_graph() -> tuple[nx.DiGraph, list[tuple[str, str]]]:
    """Edges between the library's top-level units (panogenpp.X), and every import of tools/."""
    graph, tooling = nx.DiGraph(), []
    for f in (ROOT / "panogenpp").rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        package = ".".join(parts if f.name == "__init__.py" else parts[:-1])
        unit = parts[1] if len(parts) > 1 else parts[0]
        unit = unit if unit != "__init__" else "panogenpp"
        for name in _imports(f, package if f.name != "__init__.py" else ".".join(parts[:-1])):
            top = name.split(".")
            if top[0] == "tools":
                tooling.append((str(f.relative_to(ROOT)), name))
            if top[0] == "panogenpp" and len(top) > 1 and top[1] != unit:
                graph.add_edge(unit, top[1])
    return graph, tooling


def test_the_import_graph_has_no_cycle_and_the_runtime_no_tooling():
    graph, tooling = _library_graph()
    assert ("agent", "eval") in graph.edges and ("generation", "diffusion") in graph.edges  # it reads imports
    assert list(nx.simple_cycles(graph)) == []
    assert tooling == []
    # real-data feature extraction does not know the procedural world's vocabulary
    assert not {"world", "captions"} & set(graph.successors("features"))


def test_an_import_cycle_would_be_found(tmp_path):
    graph = nx.DiGraph([("adapt", "diffusion"), ("diffusion", "adapt")])
    assert list(nx.simple_cycles(graph))


def test_every_rule_runs_the_script_of_its_name():
    rules = {}
    for smk in [ROOT / "Snakefile", *sorted((ROOT / "rules").glob("*.smk"))]:
        name = None
        for line in smk.read_text().splitlines():
            m = re.match(r"^(?:rule|checkpoint) (\w+):", line)
            if m:
                name = m.group(1)
                rules[name] = None
            m = re.match(r'^\s+"\.\./workflow_scripts/(\w+)\.py"', line)
            if m and name:
                rules[name] = m.group(1)
        assert "use rule" not in smk.read_text(), smk  # a variant of a rule would run another rule's script
    scripts = {r: s for r, s in rules.items() if s is not None}
    assert len(scripts) >= 15 and "table" in scripts and "fid_table" in scripts
    assert {r: s for r, s in scripts.items() if r != s} == {}
    assert sorted(scripts.values()) == sorted(p.stem for p in (ROOT / "workflow_scripts").glob("*.py"))


def test_the_library_keeps_no_defaults_of_the_config():
    """A config section is read by key: `.get(key, default)` on it, or a dict of defaults merged under
    it, would be a second set of defaults beside config.yaml."""
    section = re.compile(r"(?<![.\w])(cfg|config|c|pcfg|fcfg|tcfg|scfg|gcfg|acfg|wcfg|mc|tc|cc|pc)\.get\(")
    found = [f"{f.relative_to(ROOT)}:{i}" for f in (ROOT / "panogenpp").rglob("*.py")
             for i, line in enumerate(f.read_text().splitlines(), 1)
             if section.search(line) or re.match(r"^[A-Z_]*DEFAULTS\s*=", line)]
    assert found == []
