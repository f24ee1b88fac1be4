"""Move tests between test modules, with the helpers they use (a one-off tool of the tests' re-layout, kept for the
next one).

    python scripts/split_tests.py PLAN.json

PLAN is ``{"SOURCE.py": {"sections": [[FIRST_LINE, "TARGET.py"], ...], "tests": {"test_name": "TARGET.py"},
"docstrings": {"TARGET.py": "..."}}}``: every top-level statement from FIRST_LINE on goes to TARGET (until the next
section), a test named in ``tests`` to its own target. A helper (a function, class, constant or fixture that is not
a test) goes where the statements that use it go; one used from several targets is reported and left in the first,
to be moved to helpers.py by hand. Each target gets the source's imports (``ruff check --fix`` then drops the unused
ones); a target that exists is appended to. The source is removed when nothing is left of it.
"""

from __future__ import annotations

import ast
import json
import sys
from collections import defaultdict
from pathlib import Path


def _names_used(node: ast.AST) -> set[str]:
    used = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    for n in ast.walk(node):
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
            used |= {a.arg for a in n.args.args + n.args.kwonlyargs}  # fixtures by parameter name
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.isidentifier():
            used.add(n.value)  # getfixturevalue("name"), indirect parametrization
    return used


def _defined(node: ast.stmt) -> set[str]:
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return {node.name}
    if isinstance(node, ast.Assign):
        return {t.id for t in node.targets if isinstance(t, ast.Name)}
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return {node.target.id}
    return set()


def _import_block_end(tree: ast.Module) -> int:
    """The last line of the leading docstring and imports."""
    end = 0
    for node in tree.body:
        is_doc = isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and end == 0
        if is_doc or isinstance(node, ast.Import | ast.ImportFrom):
            end = node.end_lineno or node.lineno
        else:
            break
    return end


def split(source: Path, plan: dict) -> None:
    text = source.read_text()
    lines = text.splitlines(keepends=True)
    tree = ast.parse(text)
    imports = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom) and n.module != "__future__"]
    import_text = "".join("".join(lines[n.lineno - 1 : n.end_lineno]) for n in imports)
    body = [n for n in tree.body if not isinstance(n, ast.Import | ast.ImportFrom)]
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]
    sections = sorted(plan.get("sections", []))
    by_test = plan.get("tests", {})

    # each statement's text: from the end of the one before it (its comments and blank lines go with it)
    prev_end = _import_block_end(tree)
    chunks = []
    for node in body:
        start = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", []))])
        chunks.append((node, start, "".join(lines[prev_end : node.end_lineno])))
        prev_end = node.end_lineno

    def section_of(line: int) -> str | None:
        target = None
        for first, t in sections:
            if line >= first:
                target = t
        return target

    home: dict[int, str] = {}
    for i, (node, start, _) in enumerate(chunks):
        name = getattr(node, "name", "")
        if name in by_test:
            home[i] = by_test[name]
        elif name.startswith("test_") or not _defined(node):
            target = section_of(start)
            if target:
                home[i] = target
    # helpers follow their users, to a fixed point (a helper of a helper)
    defined_at = {n: i for i, (node, _, _) in enumerate(chunks) for n in _defined(node)}
    changed = True
    while changed:
        changed = False
        users: dict[int, set[str]] = defaultdict(set)
        for i, target in home.items():
            for n in _names_used(chunks[i][0]):
                j = defined_at.get(n)
                if j is not None and j != i and (j not in home or home[j] != target):
                    users[j].add(target)
        for j, targets in users.items():
            if j not in home:
                home[j] = sorted(targets)[0]
                changed = True
                if len(targets) > 1:
                    print(f"{source}: {sorted(_defined(chunks[j][0]))} used from {sorted(targets)}: kept in {home[j]}")
    out: dict[str, list[str]] = defaultdict(list)
    left = []
    for i, (node, _, chunk) in enumerate(chunks):
        if i in home:
            out[home[i]].append(chunk)
        else:
            left.append(chunk)
    for target, parts in out.items():
        _write(Path(target), import_text, "".join(parts), plan.get("docstrings", {}).get(target))
    if any(c.strip() for c in left):
        keep = "".join(lines[: _import_block_end(tree)]) + "".join(left)
        source.write_text(keep)
        print(f"{source}: kept {sum(1 for c in left if c.strip())} statements")
    else:
        source.unlink()


def _write(target: Path, import_text: str, body: str, docstring: str | None) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists():
        old = target.read_text()
        end = _import_block_end(ast.parse(old))
        old_lines = old.splitlines(keepends=True)
        head, rest = "".join(old_lines[:end]), "".join(old_lines[end:])
        target.write_text(head + "\n" + import_text + rest.rstrip("\n") + "\n\n" + body.rstrip("\n") + "\n")
    else:
        doc = f'"""{docstring}"""\n\n' if docstring else ""
        target.write_text(doc + "from __future__ import annotations\n\n" + import_text + body.rstrip("\n") + "\n")


def main() -> int:
    plan = json.loads(Path(sys.argv[1]).read_text())
    for source, p in plan.items():
        split(Path(source), p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
