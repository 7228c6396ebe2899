"""graspe stays robot-agnostic: it never imports the simulator or the harness."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import graspe

FORBIDDEN = ("pybullet", "pybullet_utils", "pybullet_data", "harness", "pinocchio", "scenarios")


def test_graspe_sources_do_not_import_simulator() -> None:
    """No module under graspe/ has an import statement naming pybullet, pinocchio, harness or scenarios."""
    root = Path(graspe.__file__).parent
    offenders = []
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [f"{path.relative_to(root)}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert not offenders, offenders


def test_importing_graspe_loads_no_simulator_module() -> None:
    """Importing every graspe module in a fresh interpreter leaves pybullet and harness unloaded."""
    code = (
        "import importlib, pkgutil, sys, graspe\n"
        "for m in pkgutil.walk_packages(graspe.__path__, 'graspe.'):\n"
        "    importlib.import_module(m.name)\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
