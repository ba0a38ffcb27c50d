"""The package's layers, checked on its own source:

    cli -> pipeline -> {io, viz} -> robot -> core -> native -> errors      (viz may import io)
    config -> core; config is read by pipeline and cli; testing -> {robot, core}

Inside the core, by what it models (the same arrows, one level down):

    core.team -> core.dmp -> core.gp;  core.dmp -> core.demos;  all -> core.choices

A module may import its own layer and the layers below it (the arrows), nothing above; a core
module likewise its own part of the core, the parts below it and the core's shared top-level
modules (``core.choices``), counting the imports made for annotations only (the two cycles the
core once had were such imports); no ``cli`` module imports another except ``cli.app`` (which
registers them) and ``cli.common`` (which they share); the module graph, annotations included,
has no cycle; no folder holds more than MAX_MODULES modules; and the core imports none of the
heavy or interactive third-party packages. Every module of the package is imported, so an
import that fails or a module that the rules do not know is caught. Each rule has a control
that shows it can fail.
"""

from __future__ import annotations

import ast
import importlib
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import gpdmp_cli

PACKAGE = Path(gpdmp_cli.__file__).resolve().parent
#: layer -> the layers it may import (besides itself)
ALLOWED = {
    "api": {"pipeline", "errors"},
    "errors": set(),
    "native": {"errors"},
    "core": {"native", "errors"},
    "robot": {"core", "native", "errors"},
    "io": {"robot", "core", "native", "errors"},
    "viz": {"io", "robot", "core", "native", "errors"},
    "config": {"core", "native", "errors"},
    "pipeline": {"io", "viz", "robot", "core", "config", "native", "errors"},
    "cli": {"pipeline", "io", "viz", "robot", "core", "config", "native", "errors"},
    "testing": {"robot", "core", "native", "errors"},
}
#: core part -> the core parts it may import (besides itself; every part may import "shared",
#: the top-level modules of the core, which import no part)
CORE_ALLOWED = {
    "shared": set(),
    "demos": set(),
    "gp": set(),
    "dmp": {"gp", "demos"},
    "team": {"dmp", "gp", "demos"},
}
CORE_FORBIDDEN = ["h5py", "typer", "rerun", "pinocchio", "matplotlib"]
#: The most modules one folder holds at one level (a larger one wants subpackages).
MAX_MODULES = 20


def layer(module: str) -> str:
    """gpdmp_cli.<layer>.<...> -> layer; errors is "errors"; the package root is "api" (its
    one public name, ``Team``, is the online team of the pipeline, imported on first use)."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__init__":
        return "api"
    if parts[1] in ("errors", "_version"):
        return "errors"
    return parts[1]


def core_part(module: str) -> str:
    """gpdmp_cli.core.<part>.<...> -> part (a subpackage of the core); the core package and its
    top-level modules (core.choices) are "shared"."""
    parts = module.split(".")
    if len(parts) >= 4 or (len(parts) == 3 and (PACKAGE / "core" / parts[2]).is_dir()):
        return parts[2]
    return "shared"


def modules() -> list[str]:
    names = ["gpdmp_cli"]
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix="gpdmp_cli."):
        names.append(info.name)
    return sorted(names)


def source_of(module: str) -> Path:
    rel = Path(*module.split(".")[1:])
    path = PACKAGE / rel
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def imports_of(module: str, source: str, annotations: bool = False) -> set[str]:
    """The gpdmp_cli modules ``source`` imports, anywhere in the file (module level or inside
    functions; in ``if TYPE_CHECKING:`` blocks only with ``annotations``); ``from gpdmp_cli.x
    import y`` counts as x.y when that is a module, else x."""
    out = set()
    package = module if source_of(module).name == "__init__.py" else module.rsplit(".", 1)[0]
    tree = ast.parse(source)
    typing_only = {  # ``if TYPE_CHECKING:`` blocks are for the type checker, not run
        id(n)
        for block in ast.walk(tree)
        if not annotations
        and isinstance(block, ast.If)
        and ast.unparse(block.test).endswith("TYPE_CHECKING")
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("gpdmp_cli")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            if not base.startswith("gpdmp_cli"):
                continue
            for a in node.names:
                full = f"{base}.{a.name}"
                out.add(full if (PACKAGE.parent / Path(*full.split("."))).exists()
                        or source_of(full).is_file() else base)  # fmt: skip
    return out - {module}


def violations(module: str, imported: set[str]) -> list[str]:
    """The layer rules broken by ``module`` importing ``imported``."""
    own = layer(module)
    if own not in ALLOWED:
        return [f"{module}: unknown layer {own!r}"]
    bad = []
    for target in sorted(imported):
        to = layer(target)
        if to != own and to not in ALLOWED[own]:
            bad.append(f"{module} ({own}) imports {target} ({to})")
        if (
            own == to == "cli"
            and module != "gpdmp_cli.cli.app"
            and target != "gpdmp_cli.cli.common"
        ):
            bad.append(f"{module} imports another cli module {target}")
    return bad


def core_violations(module: str, imported: set[str]) -> list[str]:
    """The direction rules inside the core broken by ``module`` importing ``imported``."""
    if layer(module) != "core":
        return []
    own = core_part(module)
    if own not in CORE_ALLOWED:
        return [f"{module}: unknown core part {own!r}"]
    bad = []
    for target in sorted(imported):
        to = core_part(target)
        if layer(target) == "core" and to not in (own, "shared", *CORE_ALLOWED[own]):
            bad.append(f"{module} (core.{own}) imports {target} (core.{to})")
    return bad


def graph(annotations: bool = False) -> dict[str, set[str]]:
    return {m: imports_of(m, source_of(m).read_text(), annotations) for m in modules()}


def crowded(root: Path) -> dict[str, int]:
    """The folders under ``root`` with more than MAX_MODULES modules (``*.py`` but
    ``__init__.py``) at one level, and how many."""
    counts = {
        str(d.relative_to(root)): sum(1 for f in d.glob("*.py") if f.name != "__init__.py")
        for d in [root, *root.rglob("*")]
        if d.is_dir() and d.name != "__pycache__"
    }
    return {d: n for d, n in counts.items() if n > MAX_MODULES}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Every cycle found by a depth-first search (each reported once, from its first node)."""
    found, state, stack = [], {}, []

    def visit(node: str) -> None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                found.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)
    return found


def test_every_module_imports() -> None:
    for m in modules():
        importlib.import_module(m)


def test_every_module_keeps_to_its_layer() -> None:
    bad = [v for m, imported in graph().items() for v in violations(m, imported)]
    assert bad == []


def test_the_core_imports_one_way() -> None:
    """team -> dmp -> gp, dmp -> demos, annotation-only imports included."""
    assert {core_part(m) for m in modules() if layer(m) == "core"} == set(CORE_ALLOWED)
    bad = [
        v for m, imported in graph(annotations=True).items() for v in core_violations(m, imported)
    ]
    assert bad == []


def test_the_package_has_no_import_cycle() -> None:
    assert cycles(graph(annotations=True)) == []


def test_no_folder_is_crowded() -> None:
    assert crowded(PACKAGE) == {}


@pytest.mark.parametrize(
    ("module", "source", "expected"),
    [
        ("gpdmp_cli.core.x", "from gpdmp_cli.config import Config\n", "imports gpdmp_cli.config"),
        ("gpdmp_cli.core.x", "def f():\n    import gpdmp_cli.io.model\n", "(io)"),
        ("gpdmp_cli.robot.x", "from gpdmp_cli.viz import figures\n", "(viz)"),
        ("gpdmp_cli.testing.x", "from gpdmp_cli.io.demos import read_demos\n", "(io)"),
        ("gpdmp_cli.cli.train", "from gpdmp_cli.cli.record import record\n", "another cli"),
        ("gpdmp_cli.gadgets", "import numpy\n", "unknown layer"),
    ],
)
def test_the_rules_catch_a_wrong_import(module: str, source: str, expected: str) -> None:
    """Controls: each kind of wrong import is reported."""
    found = violations(module, imports_of(module, source))
    assert any(expected in v for v in found), found


@pytest.mark.parametrize(
    ("module", "source", "expected"),
    [
        ("gpdmp_cli.core.gp.gp", "from gpdmp_cli.core.dmp.forcing import DimFit\n", "(core.dmp)"),
        (
            "gpdmp_cli.core.gp.hilbert.fit",
            "def f():\n    from gpdmp_cli.core.team import rollout\n",
            "(core.team)",
        ),
        (
            "gpdmp_cli.core.dmp.train",
            "from gpdmp_cli.core.team.model import TeamModel\n",
            "(core.team)",
        ),
        (
            "gpdmp_cli.core.dmp.forcing",
            "if TYPE_CHECKING:\n    from gpdmp_cli.core.team.model import TeamModel\n",
            "(core.team)",
        ),
        ("gpdmp_cli.core.demos.preprocess", "from gpdmp_cli.core.gp import gp\n", "(core.gp)"),
        (
            "gpdmp_cli.core.choices",
            "from gpdmp_cli.core.team.cooperation import Cooperation\n",
            "(core.team)",
        ),
        ("gpdmp_cli.core.gadgets.x", "import numpy\n", "unknown core part"),
    ],
)
def test_the_core_rules_catch_a_wrong_way_import(module: str, source: str, expected: str) -> None:
    """Controls: an import against the core's direction is reported, also one made for
    annotations only."""
    found = core_violations(module, imports_of(module, source, annotations=True))
    assert any(expected in v for v in found), found


def test_the_core_rules_pass_the_right_way() -> None:
    """Control: the imports down the arrows and of the shared modules are not reported."""
    source = (
        "from gpdmp_cli.core.choices import check_choice\n"
        "from gpdmp_cli.core.demos.demo import Demonstration\n"
        "from gpdmp_cli.core.dmp.model import AgentModel\n"
        "from gpdmp_cli.core.gp.phase_table import PhaseTable\n"
    )
    imported = imports_of("gpdmp_cli.core.team.x", source)
    assert len(imported) == 4
    assert core_violations("gpdmp_cli.core.team.x", imported) == []


def test_annotation_imports_are_seen_on_request() -> None:
    """Control: the kind of import that made the core's old cycles (forcing <-> diagnostics)."""
    source = "if TYPE_CHECKING:\n    from gpdmp_cli.core.dmp.diagnostics import Diagnostic\n"
    assert imports_of("gpdmp_cli.core.dmp.forcing", source) == set()
    assert imports_of("gpdmp_cli.core.dmp.forcing", source, annotations=True) == {
        "gpdmp_cli.core.dmp.diagnostics"
    }


def test_the_crowding_count_finds_a_crowded_folder(tmp_path: Path) -> None:
    """Control: MAX_MODULES + 1 modules in one folder are reported, MAX_MODULES are not."""
    for i in range(MAX_MODULES):
        (tmp_path / "a" / "b").mkdir(parents=True, exist_ok=True)
        (tmp_path / "a" / f"m{i}.py").write_text("")
        (tmp_path / "a" / "b" / f"m{i}.py").write_text("")
    (tmp_path / "a" / "__init__.py").write_text("")
    (tmp_path / "a" / "extra.py").write_text("")
    assert crowded(tmp_path) == {"a": MAX_MODULES + 1}


def test_the_cycle_search_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]


def _imported_after(names: list[str]) -> dict[str, list[str]]:
    """In a fresh interpreter, import ``names``; the forbidden top-level packages then in
    sys.modules."""
    code = (
        "import importlib, json, sys\n"
        f"for m in {names!r}:\n"
        "    importlib.import_module(m)\n"
        f"bad = sorted({{k.split('.')[0] for k in sys.modules}} & set({CORE_FORBIDDEN!r}))\n"
        "print(json.dumps({'bad': bad}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=120
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_core_does_not_import_io_cli_or_viewers() -> None:
    core = [m for m in modules() if layer(m) == "core"]
    assert len(core) >= 15  # every core module, imported together
    assert _imported_after(core)["bad"] == []


def test_the_probe_sees_a_forbidden_import() -> None:
    """Control: the HDF5 helpers of the io layer do import h5py, and the probe reports it."""
    assert _imported_after(["gpdmp_cli.io.hdf5.files"])["bad"] == ["h5py"]
