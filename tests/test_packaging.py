"""The installed package: one namespace, a wheel that survives a hostile working directory, one-way imports,
third-party detectors through entry points, and the README's Python API as written."""

import ast
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PIP = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]

#: Layers of the architecture (docs/architecture.md): a package may import its own layer's package or lower layers only.
LAYERS = {"data": 0, "observers": 1, "representations": 1, "learned": 2, "compare": 3, "testing": 4}


def _imports(path: Path) -> set[str]:
    """Every ``contactbench.<package>`` a module imports, at module level or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        found |= {n.split(".")[1] for n in names if n.startswith("contactbench.") and n.count(".") >= 1}
    return found


def test_dependencies_point_one_way():
    upward = []
    for package, layer in LAYERS.items():
        files = [REPO / "testing.py"] if package == "testing" else sorted((REPO / package).rglob("*.py"))
        for path in files:
            for target in _imports(path):
                if target == package:
                    continue
                if LAYERS.get(target, 99) >= layer:
                    upward.append(f"{path.relative_to(REPO)} imports contactbench.{target}")
    assert not upward, "imports against the layering: " + "; ".join(upward)


def test_the_import_walk_sees_an_upward_import(tmp_path):
    """The check above can fail: a module of `data` importing `compare` is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from contactbench.compare.registry import make\n")
    assert _imports(bad) == {"compare"}


def _module_files(root: Path) -> dict[str, Path]:
    """Every module of the package rooted at ``root`` (the repository), by its dotted name."""
    files = [root / "__init__.py", root / "testing.py"]
    files += [path for package in LAYERS if package != "testing" for path in sorted((root / package).rglob("*.py"))]
    modules = {}
    for path in files:
        if path.is_file():
            parts = ["contactbench", *path.relative_to(root).with_suffix("").parts]
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _lazy_exports(path: Path) -> dict[str, str]:
    """A package root's ``_NAMES`` (public name -> submodule), which it imports on first use."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_NAMES" for t in node.targets):
            return ast.literal_eval(node.value)
    return {}


def _import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the contactbench modules it imports: module level, inside functions and under TYPE_CHECKING.

    ``from package import name`` points at the submodule ``name`` when there is one, at the submodule
    a lazy package root takes ``name`` from, and at the package otherwise.
    """
    modules = _module_files(root)
    lazy = {name: _lazy_exports(path) for name, path in modules.items() if path.name == "__init__.py"}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*parts, base] if base else parts)
                for alias in node.names:
                    if f"{base}.{alias.name}" in modules:
                        targets.append(f"{base}.{alias.name}")
                    elif alias.name in lazy.get(base, {}):
                        targets.append(f"{base}.{lazy[base][alias.name]}")
                    else:
                        targets.append(base)
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while not component or component[-1] != node:
                component.append(stack.pop())
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(found)


def test_no_import_cycle():
    cycles = _cycles(_import_graph(REPO))
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_check_sees_a_cycle_hidden_in_functions(tmp_path):
    """A cycle made of function-level and lazy imports is still a cycle."""
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "__init__.py").write_text('_NAMES = {"Thing": "b"}\n')
    (tmp_path / "data" / "a.py").write_text("def f():\n    from contactbench.data import Thing\n")
    (tmp_path / "data" / "b.py").write_text("from . import c\n")
    (tmp_path / "data" / "c.py").write_text("def g():\n    import contactbench.data.a\n")
    assert _cycles(_import_graph(tmp_path)) == [["contactbench.data.a", "contactbench.data.b", "contactbench.data.c"]]


def _private_imports(root: Path, package: str = "contactbench") -> list[str]:
    """``module imports other._name`` for every private name a module of ``package`` takes from another module."""
    found = []
    for name, path in _module_files(root).items():
        if name != package and not name.startswith(package + "."):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module != name:
                found += [f"{name} imports {node.module}.{alias.name}" for alias in node.names
                          if alias.name.startswith("_") and not alias.name.startswith("__")]
    return sorted(found)


def test_no_compare_module_imports_another_modules_private_names(tmp_path):
    """The report's and the studies' shared helpers are public (`compare.rendering`, `compare.plots`,
    `compare.summary`): no module of compare reaches into another's ``_name``; the check sees a private
    name imported inside a function."""
    found = _private_imports(REPO, "contactbench.compare")
    assert not found, "; ".join(found)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "a.py").write_text("def f():\n    from contactbench.data.b import _helper, public\n")
    assert _private_imports(tmp_path) == ["contactbench.data.a imports contactbench.data.b._helper"]


def _source_copy(source: Path, target: Path) -> Path:
    """A copy of a source tree without build outputs, so that building never writes into the repository."""
    skip = shutil.ignore_patterns(
        ".venv", ".git", "build", "dist", "reports", "*.egg-info", "__pycache__", ".pytest_cache"
    )
    shutil.copytree(source, target, ignore=skip)
    return target


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    source = _source_copy(REPO, tmp_path_factory.mktemp("src") / "contactbench")
    subprocess.run([*PIP, "wheel", "--no-deps", "--no-build-isolation", "-w", str(out), str(source)], check=True,
                   capture_output=True, text=True)
    [path] = out.glob("contactbench-*.whl")
    return path


def test_wheel_installs_beside_a_hostile_data_package(wheel, tmp_path):
    import zipfile

    names = zipfile.ZipFile(wheel).namelist()
    assert "contactbench/data/recording.py" in names and "contactbench/compare/protocol_files/exp2.toml" in names
    assert not any(n.startswith(("data/", "compare/", "tests/")) for n in names), "top-level packages leaked"
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = Path(
        subprocess.run(
            [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    subprocess.run([*PIP, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)], check=True)
    # the dependencies (numpy, ...) come from this venv's site-packages, appended after the wheel's
    ours = sysconfig.get_paths()["purelib"]
    (site / "zz_dependencies.pth").write_text(ours + "\n")
    work = tmp_path / "work"
    (work / "data").mkdir(parents=True)
    (work / "data" / "__init__.py").write_text("raise ImportError('the user data package was imported')\n")
    code = ("import contactbench.data.recording as r, contactbench.compare.protocols as p, data; "
            "print(r.__file__); print(sorted(p.builtin_protocols()))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    result = subprocess.run(
        [str(venv / "bin" / "python"), "-c", code], cwd=work, capture_output=True, text=True, env=env
    )
    assert "the user data package was imported" in result.stderr  # the user's `data` is theirs ...
    code = ("import contactbench.data.recording as r, contactbench.compare.protocols as p; print(r.__file__); "
            "print(sorted(p.builtin_protocols()))")
    result = subprocess.run(
        [str(venv / "bin" / "python"), "-c", code], cwd=work, capture_output=True, text=True, env=env
    )
    assert result.returncode == 0, result.stderr
    location, protocols = result.stdout.splitlines()
    assert location.startswith(str(site)) and "exp2" in protocols  # ... and ours is the wheel's


def test_plugin_detector_joins_list_and_run(tmp_path):
    from contactbench.data.sim import DatasetSpec, generate_dataset

    target = tmp_path / "plugins"
    source = _source_copy(REPO / "tests" / "plugin_example", tmp_path / "plugin_src")
    subprocess.run([*PIP, "install", "--no-deps", "--no-build-isolation", "--target", str(target), str(source)],
                   check=True, capture_output=True, text=True)
    env = {**os.environ, "PYTHONPATH": str(target)}
    compare = [sys.executable, "-m", "contactbench.compare.cli"]
    listed = subprocess.run([*compare, "list"], capture_output=True, text=True, env=env)
    assert listed.returncode == 0 and "tauj-step" in listed.stdout, listed.stderr
    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=3,
        recordings_per_gesture=1,
        touches_per_recording=3,
        free_motion_recordings=0,
    )
    data = generate_dataset(tmp_path / "sim", spec, n_jobs=1).root
    out = tmp_path / "run"
    ran = subprocess.run(
        [
            *compare,
            "run",
            "-d",
            "tauj-step",
            "-d",
            "momentum",
            "--protocol",
            "exp2",
            "--data",
            str(data),
            "--out",
            str(out),
            "--no-tune",
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert ran.returncode == 0, ran.stderr
    assert "| tauj-step | baseline |" in (out / "report.md").read_text()


def test_a_broken_plugin_is_a_warning_in_the_list(tmp_path):
    """`compare list` lists the built-ins and the working plugins, one warning line per broken one, exit 0."""
    info = tmp_path / "broken_plugins-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugins\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[contactbench.detectors]\nmissing-module = no_such_module:Detector\n"
                                           "not-a-detector = os:getcwd\n")
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)
    listed = subprocess.run([sys.executable, "-m", "contactbench.compare.cli", "list"], capture_output=True, text=True,
                            env={**os.environ, "PYTHONPATH": path})
    assert listed.returncode == 0, listed.stderr
    assert "momentum " in listed.stdout and "franka-threshold" in listed.stdout
    assert "missing-module" not in listed.stdout and "not-a-detector" not in listed.stdout
    warnings = [line for line in listed.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 2, listed.stderr
    assert any("missing-module" in w and "no_such_module" in w for w in warnings)
    assert any("not-a-detector" in w and "did not return a Detector" in w for w in warnings)


def test_plugin_class_passes_the_contract(tmp_path):
    sys.path.insert(0, str(REPO / "tests" / "plugin_example"))
    try:
        from cb_example_plugin import TauJStep

        from contactbench.testing import check_detector

        assert "check_stream_equals_batch" in check_detector(TauJStep)
    finally:
        sys.path.remove(str(REPO / "tests" / "plugin_example"))


def test_readme_python_api_runs_as_written():
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Python API", 1)[1].split("\n## ", 1)[0]
    [code] = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    from conftest import REALDATA

    env = dict(os.environ, REALDATA=str(REALDATA))  # the README reads the trials' folder from $REALDATA
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=600, env=env
    )
    assert result.returncode == 0, result.stderr
    assert "ACC" in result.stdout


def test_both_console_scripts_run():
    for script in ("compare", "contactbench"):
        result = subprocess.run([str(Path(sys.executable).parent / script), "--help"], capture_output=True, text=True)
        assert result.returncode == 0 and "Compare model-based and learned" in result.stdout
