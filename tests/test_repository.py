"""Repository hygiene that CI enforces: ruff clean, README commands match .ci/run, imports point one way."""

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("ruff") is None, reason="ruff not installed (it is in the 'test' extra)")
def test_ruff_clean():
    proc = subprocess.run(["ruff", "check", "."], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"^(pip install .*)$", readme, flags=re.M)
    assert len(commands) >= 2, commands
    test_cmd = next(c for c in commands if "pytest" in c)
    assert test_cmd in (ROOT / ".ci" / "run").read_text()


CLI = ROOT / "mrctrl" / "cli"


def _library_files(pkg: str) -> list[Path]:
    """The package's modules, the command-line package excluded (it sits on top of all three)."""
    return [p for p in (ROOT / pkg).rglob("*.py") if CLI not in p.parents]


def _module_imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def _imports(pkg: str) -> set[str]:
    return {name.split(".")[0] for path in _library_files(pkg) for name in _module_imports(path)}


def test_imports_point_one_way():
    """controllers -> mrctrl <- analysis: the core imports neither branch, the branches not each other."""
    assert not _imports("mrctrl") & {"controllers", "analysis"}
    assert "analysis" not in _imports("controllers")
    assert "controllers" not in _imports("analysis")


def test_argparse_only_in_the_command_line_package():
    users = [str(p.relative_to(ROOT)) for pkg in ("mrctrl", "controllers", "analysis") for p in _library_files(pkg)
             if "argparse" in _module_imports(p)]
    assert not users, f"argparse outside mrctrl/cli: {users}"


def test_baselines_do_not_import_mpc_internals():
    for name in ("lqr.py", "geometric.py", "common.py", "targets.py", "observer.py"):
        tree = ast.parse((ROOT / "controllers" / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                module = ("." * node.level) + (node.module or "")
                assert not module.startswith(".mpc") and "controllers.mpc" not in module, (name, module)


# Calls that decide something about a matrix (rank, null space, pseudo-inverse) or compute an attainable set.
# Outside mrctrl they must come from mrctrl.linalg / mrctrl.capability.
FORBIDDEN_CALLS = {"matrix_rank", "pinv", "svd", "null_space", "linprog", "ConvexHull", "lstsq_rank", "orth"}


def _root(node: ast.AST) -> str | None:
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def test_no_rank_pseudo_inverse_or_attainable_set_outside_the_core():
    offenders = []
    for pkg in ("controllers", "analysis"):
        for path in _library_files(pkg):
            tree = ast.parse(path.read_text())
            core_names = {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                          and (node.module or "").startswith("mrctrl") for a in node.names}
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and not (node.module or "").startswith("mrctrl"):
                    offenders += [f"{path.relative_to(ROOT)} imports {a.name} from {node.module}" for a in node.names
                                  if a.name in FORBIDDEN_CALLS]
                elif isinstance(node, ast.Attribute) and node.attr in FORBIDDEN_CALLS \
                        and _root(node) not in core_names:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} uses {node.attr}")
    assert not offenders, "ask mrctrl.capability / mrctrl.linalg instead:\n" + "\n".join(offenders)


def test_the_guard_would_catch_a_rank_computed_in_a_controller(tmp_path, monkeypatch):
    """The guard above is not vacuous: a module computing its own rank is reported."""
    pkg = tmp_path / "controllers"
    pkg.mkdir()
    (pkg / "rogue.py").write_text("import numpy as np\n\ndef rank(E):\n    return np.linalg.matrix_rank(E)\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "CLI", tmp_path / "mrctrl" / "cli")
    (tmp_path / "analysis").mkdir()
    with pytest.raises(AssertionError, match="rogue.py:4 uses matrix_rank"):
        test_no_rank_pseudo_inverse_or_attainable_set_outside_the_core()


def test_every_package_is_installed_by_pip_install():
    """`pip install .` ships every package (a hand-written list once left out mrctrl.cli and others)."""
    import fnmatch

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = sorted(".".join(p.parent.relative_to(ROOT).parts) for top in ("mrctrl", "controllers", "analysis")
                      for p in (ROOT / top).rglob("__init__.py"))
    if "packages" in config and isinstance(config["packages"], list):
        missing = [p for p in packages if p not in config["packages"]]
    else:
        include = config["packages"]["find"]["include"]
        missing = [p for p in packages if not any(fnmatch.fnmatch(p, pat) for pat in include)]
    assert not missing, f"not installed by `pip install .`: {missing}"
