"""The harness's layout: no import circle between its modules, and the README's layout section names every
package (and nothing that is not there)."""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HARNESS = ROOT / "harness"


def module_name(path: Path, base: Path) -> str:
    """Dotted name of a module file under `base` (a package's __init__.py is the package)."""
    parts = path.relative_to(base).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path = HARNESS) -> dict[str, set[str]]:
    """Module -> the harness modules it imports, from every import statement in it (module level, inside
    functions and under `if TYPE_CHECKING:` alike: a circle that only a lazy import hides is still a circle).
    `from package import name` counts as importing package.name when that is a module, else the package."""
    files = {module_name(p, root.parent): p for p in root.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                edges.update(a.name for a in node.names if a.name in files)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:
                    full = f"{target}.{alias.name}"
                    if full in files:
                        edges.add(full)
                    elif target in files:
                        edges.add(target)
        edges.discard(name)
        graph[name] = edges
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_circle() -> None:
    assert circles(import_graph()) == []


def test_a_circle_is_found(tmp_path: Path) -> None:
    """The check itself: a lazy import inside a function that closes a circle is reported."""
    pkg = tmp_path / "harness"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from harness.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from .. import a\n    return a\n")
    assert circles(import_graph(pkg)) == [["harness.a", "harness.sub.b"]]


def layout_section() -> str:
    """The README's layout section: the code block under '## Layout'."""
    text = (ROOT / "README.md").read_text()
    match = re.search(r"^## Layout\n.*?```text\n(.*?)```", text, re.S | re.M)
    assert match, "README.md has no '## Layout' section with a ```text block"
    return match.group(1)


def test_readme_layout_names_every_package() -> None:
    layout = layout_section()
    packages = sorted(p.parent.name for p in HARNESS.glob("*/__init__.py"))
    assert packages, "harness/ has no packages"
    missing = [p for p in packages if not re.search(rf"^\s+{p}/\s", layout, re.M)]
    assert missing == [], f"packages of harness/ not named in the README's layout: {missing}"
    named = re.findall(r"^  (\w+)/\s", layout, re.M)
    gone = [n for n in named if not (HARNESS / n).is_dir()]
    assert gone == [], f"the README's layout names folders harness/ does not have: {gone}"
