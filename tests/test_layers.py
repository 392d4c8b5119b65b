"""The package layout contract: one import name, and layers that import only downwards.

flexsat.LAYERS orders the layers core < plant < controllers < fmus < cosim < app; a module of one layer may
import flexsat modules of its own layer and of the layers below it, never above. Read from the sources with
`ast` (every import statement, top level or inside a function), so a lazy import is held to the rule too.
"""
from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import flexsat

ROOT = Path(__file__).resolve().parent.parent


def _modules(layer: str):
    folder = flexsat.layer_dir(layer)
    for path in sorted(folder.rglob("*.py")):
        yield path, f"flexsat.{layer}." + ".".join(path.relative_to(folder).with_suffix("").parts)


def _imported(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every flexsat import in `path` (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names]
    return [(line, name) for line, name in found if name.startswith("flexsat.")]


def _layer_of(name: str) -> str | None:
    part = name.split(".")[1]
    return part if part in flexsat.LAYERS else None


@pytest.mark.parametrize("layer", flexsat.LAYERS)
def test_no_upward_import(layer):
    allowed = set(flexsat.layers_up_to(layer))
    violations = []
    for path, module in _modules(layer):
        for line, name in _imported(path, module):
            target = _layer_of(name)
            if target is not None and target not in allowed:
                violations.append(f"{path.relative_to(ROOT)}:{line} imports {name} (layer {target!r} is above {layer!r})")
    assert not violations, "\n".join(violations)


def test_contract_catches_an_upward_import(tmp_path):
    """The checker itself: a plant module importing the master is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from flexsat.cosim.master import Master\n    from ..app import cli\n")
    names = [n for _, n in _imported(bad, "flexsat.plant.bad")]
    assert "flexsat.cosim.master" in names and "flexsat.app.cli" in names
    assert {_layer_of(n) for n in names} - set(flexsat.layers_up_to("plant")) == {"cosim", "app"}


def test_every_package_folder_is_installed():
    """pyproject's explicit package list covers every folder of a layer that holds an __init__.py."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    mapping = config["package-dir"]
    assert set(mapping) >= {"flexsat"} | {f"flexsat.{layer}" for layer in flexsat.LAYERS}
    for layer in flexsat.LAYERS:
        folder = ROOT / mapping[f"flexsat.{layer}"]
        for init in folder.rglob("__init__.py"):
            package = ".".join(("flexsat", layer) + init.parent.relative_to(folder).parts)
            assert package in listed, f"{init.relative_to(ROOT)}: package {package} missing from pyproject.toml"


def test_one_import_name_outside_the_checkout(tmp_path):
    """Outside the checkout the layers are reachable only under flexsat (no top-level `plant`, `cosim`, ...)."""
    code = ("import importlib.util, flexsat.plant, flexsat.app.cli\n"
            "print([n for n in ('plant', 'controllers', 'fmus', 'cosim', 'core', 'app') "
            "if importlib.util.find_spec(n) is not None])")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
