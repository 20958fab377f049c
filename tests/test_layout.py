"""The layout holds its direction: ins/ is pure math, hal/ knows nothing of daq/, the
daemon's package never reaches post-processing, benchmarks, studies or the command line,
no library module reaches up into cli/, and no import cycle anywhere (lazy imports in
functions included; ``if TYPE_CHECKING:`` blocks excluded)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ins", "hal", "daq")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project's modules that module ``name`` imports (a name imported from a package
    counts as its submodule where there is one)."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if _type_checking(child):
                continue
            if isinstance(child, ast.Import):
                out.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - (child.level - 1)]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in child.names)
            visit(child)

    visit(tree)
    return {m for m in out if m in known and m != name}


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: _imports(m, p, known) for m, p in mods.items()}


def _under(mod: str, *pkgs: str) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in pkgs)


def test_ins_is_pure_math_and_hal_knows_no_daemon():
    graph = _graph()
    bad = [
        (m, d)
        for m, deps in graph.items()
        if _under(m, "ins")
        for d in deps
        if not _under(d, "ins")
    ]
    bad += [
        (m, d) for m, deps in graph.items() if _under(m, "hal") for d in deps if _under(d, "daq")
    ]
    assert bad == []


def test_the_daemon_never_imports_post_processing_benchmarks_studies_or_the_cli():
    graph = _graph()
    forbidden = ("daq.post", "daq.bench", "daq.study", "daq.cli")
    bad = [
        (m, d)
        for m, deps in graph.items()
        if _under(m, "daq.daemon")
        for d in deps
        if _under(d, *forbidden)
    ]
    assert bad == []


def test_the_recording_and_the_outputs_are_libraries_below_the_daemon():
    graph = _graph()
    above = ("daq.daemon", "daq.post", "daq.bench", "daq.study", "daq.cli", "daq.web")
    bad = [
        (m, d)
        for m, deps in graph.items()
        if _under(m, "daq.record", "daq.outputs")
        for d in deps
        if _under(d, *above)
    ]
    assert bad == []


def test_no_library_module_reaches_up_into_the_cli():
    graph = _graph()
    bad = [
        (m, d)
        for m, deps in graph.items()
        if not _under(m, "daq.cli")
        for d in deps
        if _under(d, "daq.cli")
    ]
    assert bad == []


def test_no_import_cycle():
    graph = _graph()
    # a package's __init__ importing its own submodules is not a cycle back to it
    edges = {m: {d for d in deps if not d.startswith(m + ".")} for m, deps in graph.items()}
    seen: dict[str, int] = {}  # 1: on the path, 2: done
    cycles: list[list[str]] = []

    def walk(m: str, path: list[str]) -> None:
        seen[m] = 1
        for d in sorted(edges[m]):
            if seen.get(d) == 1:
                cycles.append(path[path.index(d) :] + [d] if d in path else [m, d])
            elif d not in seen:
                walk(d, path + [d])
        seen[m] = 2

    for m in sorted(edges):
        if m not in seen:
            walk(m, [m])
    assert cycles == []


def test_starting_the_daemon_loads_no_post_processing_benchmark_study_or_cli():
    code = (
        "import sys; import daq.daemon.service, daq.daemon.fakeboard; "
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in (['daq', 'post'], "
        "['daq', 'bench'], ['daq', 'study'], ['daq', 'cli'])))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        check=True,
    ).stdout.strip()
    assert out == "[]"


# A daemon on a real board, built as far as it goes without the board: its config read,
# the Daemon, its source (not opened), ring, acquisition (not started) and pipeline, and
# frames at rest through the pipeline; then which simulator modules it loaded.
_REAL_BOARD = """
import sys
from collections import defaultdict

import numpy as np
import zmq

from daq.config import load_config
from daq.daemon.acquisition import Acquisition
from daq.daemon.pipeline import Pipeline
from daq.daemon.ring import FrameRing
from daq.daemon.service import Daemon
from hal.frames import FrameBlock
from hal.source import make_source

for path in sys.argv[1:]:
    cfg = load_config(path)
    assert cfg.source.kind != "fake", path
    cfg = cfg.model_copy(update={"calibration": None})  # /etc/insd's is not here
    d = Daemon(cfg, status_line=False)
    src = make_source(cfg.source)
    ring = FrameRing(4096, cfg.source.nch)
    ctx = zmq.Context()
    Acquisition(src, ring, ctx, cfg.daemon.reopen_backoff, cfg.daemon.read_frames)
    p = Pipeline(cfg.navigation.nav_config(), d.calibration, "s", lambda *a: None,
                 defaultdict(int), rate_hz=d.rate)
    n = 2000
    at_rest = d.calibration.to_counts(np.tile([0.0, 0.0, 9.8, 0.0, 0.0, 0.0], (n, 1)))
    p.feed(FrameBlock(np.arange(n), np.arange(n) / d.rate, at_rest, np.zeros(n, np.uint16)))
    assert p.position == n, p.position
    ctx.term()
print(sorted(m for m in sys.modules if m == "hal.sim" or m.startswith("hal.sim.")))
"""


def test_a_daemon_on_a_real_board_loads_no_simulator(tmp_path):
    named = tmp_path / "mems.toml"  # an IMU given by a preset's name
    named.write_text(
        '[source]\nkind = "serial"\nport = "/dev/ttyUSB0"\n[navigation]\nimu = "mems"\n'
    )
    configs = ["config/insd.toml", "config/examples/can.toml", str(named)]
    out = subprocess.run(
        [sys.executable, "-c", _REAL_BOARD, *configs],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
