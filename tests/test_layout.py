"""The layout shows the architecture: no import cycle between the library's packages, the runtime
imports nothing of tools/, every rule runs the script of its own name, and the library takes its
settings from the config instead of keeping defaults of its own."""

import ast
import re
import sys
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
                out += ([".".join(base + [node.module])] if node.module
                        else [".".join(base + [a.name]) for a in node.names])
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


# --------------------------------------------------------------------------- the README and docs/

DOC_PAGES = ("pipeline", "agent", "study", "real-run", "cluster", "configuration", "troubleshooting",
             "tests", "FORMATS")


def _bash_blocks(text: str) -> list[list[str]]:
    """The commands of each ```bash block, one list per block: lines joined at `\\`, comments dropped."""
    blocks = re.findall(r"^```bash\n(.*?)^```", text, flags=re.S | re.M)
    out = []
    for block in blocks:
        joined = re.sub(r"\s*\\\n\s*", " ", block)
        out.append([line.split("  #")[0].strip() for line in joined.splitlines()
                    if line.strip() and not line.lstrip().startswith("#")])
    return out


def _steps(line: str) -> list[str]:
    return [s.strip() for s in line.split("&&")]


def test_the_readme_commands_are_what_ci_runs():
    """The README's first two commands, the set-up with the main job and the test command, are the
    steps .ci/run runs on a fresh clone, in its order: a change to one must be made to the other."""
    blocks = _bash_blocks((ROOT / "README.md").read_text())
    install, test = blocks[0], blocks[1]
    assert len(install) == 1 and len(test) == 1
    install, test = _steps(install[0]), _steps(test[0])
    assert install[-1] == "snakemake --cores 2 results/r2r_table.csv"
    assert install[1] == test[0] == ". .venv/bin/activate"
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.lstrip().startswith("#")]
    # .ci/run's own preamble (strict mode, the clone's root, a fresh venv), then the README's steps
    preamble = ["set -euo pipefail", 'cd "$(dirname "$0")/.."', "rm -rf .venv"]
    assert ci == [*preamble, *install[:-1], test[-1]]
    assert test[-1] == "bash tests/run.sh" and (ROOT / "tests" / "run.sh").exists()


def test_the_command_parser_sees_a_changed_command():
    text = "x\n```bash\npython3 -m venv .venv && . .venv/bin/activate \\\n   && pip install -e .  # here\n```\n"
    assert _bash_blocks(text) == [["python3 -m venv .venv && . .venv/bin/activate && pip install -e ."]]
    assert _steps(_bash_blocks(text)[0][0])[2] == "pip install -e ."
    assert _bash_blocks(text.replace("-e .", "-e .[dev]"))[0] != _bash_blocks(text)[0]


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation but `-` and `_` dropped, spaces to `-`."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    seen, out = {}, set()
    in_code = False
    for line in path.read_text().splitlines():
        in_code ^= line.startswith("```")
        m = None if in_code else re.match(r"^#{1,6} (.+)$", line)
        if m:
            slug = _slug(m.group(1))
            out.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
            seen[slug] = seen.get(slug, 0) + 1
    return out


def _broken_links(page: Path) -> list[str]:
    """The page's relative links whose file, or whose heading after `#`, does not exist."""
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
        if re.match(r"^[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists() or (anchor and dest.suffix == ".md" and anchor not in _anchors(dest)):
            broken.append(f"{page.relative_to(ROOT)}: {target}")
    return broken


def test_the_readme_is_short_and_links_every_docs_page():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 160
    linked = set(re.findall(r"\]\(docs/([\w-]+)\.md", readme))
    assert linked == set(DOC_PAGES)
    assert sorted(p.stem for p in (ROOT / "docs").glob("*.md")) == sorted(DOC_PAGES)


def test_every_link_of_the_readme_and_docs_resolves():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert [b for p in pages for b in _broken_links(p)] == []


def test_a_broken_link_or_anchor_is_found(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "a.md").write_text("# Targets go before `--configfile`\n\n```\n# not a heading\n```\n")
    assert _anchors(tmp_path / "a.md") == {"targets-go-before---configfile"}
    page = tmp_path / "b.md"
    page.write_text("[x](a.md#targets-go-before---configfile) [y](a.md#not-a-heading) [z](c.md) [w](https://x.org/q)")
    assert _broken_links(page) == ["b.md: a.md#not-a-heading", "b.md: c.md"]


def test_every_docs_page_opens_with_what_it_is_for():
    """Each page's first paragraph after its title says which reader's question it answers."""
    for name in DOC_PAGES:
        if name == "FORMATS":
            continue
        first = (ROOT / "docs" / f"{name}.md").read_text().split("\n\n")[1]
        assert first.startswith("This page is for "), name


def test_the_readme_table_excerpt_names_the_table_writers_columns():
    """The README's excerpt of results/r2r_table.csv uses the headers panogenpp.tables writes."""
    from panogenpp.tables import COLUMNS, COMPARED, HEADERS, SPLITS

    readme = (ROOT / "README.md").read_text()
    header = next(line for line in readme.splitlines() if line.startswith("| method | experiment | seeds |"))
    written = {f"{s} {HEADERS.get(c, c)}" for s in SPLITS for c in COLUMNS}
    written |= {f"{s} Δ{m} vs {ref}" for s in SPLITS for m in COMPARED for ref in ("DUET", "PanoGen")}
    cells = [c.strip() for c in header.strip("|").split("|")][3:]
    assert cells and set(cells) <= written, set(cells) - written


def test_every_line_fits_the_repository_line_length():
    """pyproject.toml's [tool.ruff] line-length holds everywhere: ruff checks the Python files, and
    the rule files and the Snakefile (Python that ruff cannot parse) are measured here."""
    import subprocess
    import tomllib

    limit = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]["line-length"]
    run = subprocess.run([sys.executable, "-m", "ruff", "check", "--select", "E501", "--output-format", "concise", "."],
                         cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-1000:]
    long = [f"{p.relative_to(ROOT)}:{n}" for p in [ROOT / "Snakefile", *sorted((ROOT / "rules").glob("*.smk"))]
            for n, line in enumerate(p.read_text().splitlines(), start=1) if len(line) > limit]
    assert not long, long
