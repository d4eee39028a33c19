"""The arrows of docs/architecture.md that must never break, counting the imports inside
functions too (a lazy import is still an arrow). The cycle check is tests/test_import_cycles.py."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "darlei"

RULES: dict[str, tuple[str, ...]] = {
    "faults": ("registry", "config", "contracts", "morphology", "sim", "worlds", "tasks", "rl",
               "store", "evolution", "execution", "experiments", "analysis", "render", "envs",
               "bench", "cli"),
    "registry": ("config", "contracts", "morphology", "sim", "worlds", "tasks", "rl", "store",
                 "evolution", "execution", "experiments", "analysis", "render", "envs", "bench",
                 "cli"),
    "config": ("contracts", "morphology", "sim", "worlds", "tasks", "rl", "store", "evolution",
               "execution", "experiments", "analysis", "render", "envs", "bench", "cli"),
    "contracts": ("morphology", "sim", "worlds", "tasks", "rl", "store", "evolution",
                  "execution", "experiments", "analysis", "render", "envs", "bench", "cli"),
    "store": ("rl", "tasks", "sim", "worlds", "evolution", "execution", "experiments", "render",
              "envs", "bench", "cli"),
    "rl": ("morphology", "evolution", "execution", "experiments", "store", "analysis", "cli"),
    "tasks": ("morphology", "rl", "evolution", "execution", "experiments", "store", "analysis",
              "cli"),
    "analysis": ("evolution", "execution", "experiments", "rl", "tasks", "sim", "worlds",
                 "render", "envs", "bench", "cli"),
    "evolution": ("experiments", "analysis", "cli"),
    "execution": ("evolution", "experiments", "analysis", "cli"),
    "morphology": ("tasks", "rl", "store", "evolution", "execution", "experiments", "analysis",
                   "cli"),
}
"""A part -> the parts it must not import. Nothing imports the CLI (checked for every part)."""


def part_of(module: str) -> str | None:
    """'darlei.store.db' -> 'store'; 'darlei.registry' -> 'registry'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "darlei" else None


def imports_of(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m.startswith("darlei.")}


def files_of(part: str) -> list[Path]:
    single = PACKAGE / f"{part}.py"
    return [single] if single.is_file() else sorted((PACKAGE / part).rglob("*.py"))


@pytest.mark.parametrize("part", sorted(RULES))
def test_part_imports_none_of_what_it_must_not(part: str) -> None:
    files = files_of(part)
    assert files, part
    bad = sorted(f"{f.relative_to(PACKAGE.parent)} imports {m}" for f in files
                 for m in imports_of(f) if part_of(m) in RULES[part])
    assert bad == []


def test_nothing_outside_the_cli_imports_it() -> None:
    bad = sorted(f"{f.relative_to(PACKAGE.parent)} imports {m}" for f in PACKAGE.rglob("*.py")
                 if "cli" not in f.relative_to(PACKAGE).parts[:1] and f.name != "__main__.py"
                 for m in imports_of(f) if part_of(m) == "cli")
    assert bad == []


def test_every_part_has_its_rules_or_is_named_free() -> None:
    """A new part is placed on purpose: it gets rules here or joins the free ones."""
    free = {"errors", "seeding", "io", "formatting", "threads", "terminal", "sim", "worlds",
            "render", "envs", "bench", "cli", "experiments", "memory", "api", "__init__",
            "__main__"}
    parts = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.is_file() and p.suffix == ".py") or (p / "__init__.py").is_file()}
    assert parts - set(RULES) - free == set()
