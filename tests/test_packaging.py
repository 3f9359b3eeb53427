"""The installed wheel, not the source tree: the card's folders ship inside the `cogagent`
namespace, the data files come along, and nothing claims a generic top-level name."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# source folder -> where it lives in the installed distribution, as pyproject.toml maps it
_PACKAGE_DIR = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
    "package-dir"
]
MAPPED = {src: pkg.replace(".", "/") for pkg, src in _PACKAGE_DIR.items()}
_JUNK = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", "__pycache__", ".venv",
                               ".pytest_cache", ".ruff_cache", "runs", "*.gguf", "*.pyc")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build from a copy so the shared working tree gets no build/ or egg-info writes."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=_JUNK)
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation",
         "-w", str(tmp / "dist"), "-q"],
        cwd=src, capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    (whl,) = (tmp / "dist").glob("cogagent-*.whl")
    return whl


@pytest.fixture(scope="module")
def names(wheel: Path) -> set[str]:
    with zipfile.ZipFile(wheel) as z:
        return set(z.namelist())


def test_wheel_ships_the_mapped_folders(names: set[str]) -> None:
    for required in ("cogagent/__init__.py", "cogagent/cli.py", "cogagent/backends/__init__.py",
                     "cogagent/prompts/__init__.py", "cogagent/grammars/__init__.py",
                     "cogagent/models/__init__.py", "cogagent/sim/kitchen.py",
                     "cogagent/sim/scenes/train_kitchen.json",
                     "cogagent/sim/scenes/test_kitchen.json"):
        assert required in names, f"{required} missing from the wheel"


def test_wheel_claims_only_the_cogagent_name(names: set[str]) -> None:
    tops = {n.split("/", 1)[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"cogagent"}
    for generic in ("backends", "prompts", "models", "grammars", "tests", "benchmarks",
                    "examples", "rules", "rulesets", "sim"):
        assert generic not in tops


def test_every_source_package_and_data_file_is_in_the_wheel(names: set[str]) -> None:
    """A package or data file added to the tree but not to pyproject.toml would be
    missing only from installs; catch it here. Code folders must ship every module, the
    data folders every file, the kitchens every .json."""
    data_folders = {"prompts", "grammars", "models", "examples/rules"}  # rule sets whole
    assert MAPPED
    for folder, dest in MAPPED.items():
        checked = 0
        for f in sorted((ROOT / folder).rglob("*")):
            rel = f.relative_to(ROOT / folder)
            if f.is_dir() or "__pycache__" in rel.parts or f.suffix == ".pyc":
                continue
            wanted = (folder in data_folders or f.suffix == ".py"
                      or (rel.parts[:2] == ("sim", "scenes") and f.suffix == ".json"))
            if wanted:
                assert f"{dest}/{rel.as_posix()}" in names, f"{folder}/{rel} is not in the wheel"
                checked += 1
        assert checked, f"{folder} has no file to ship"


def test_wheel_declares_the_cogagent_command(wheel: Path, names: set[str]) -> None:
    with zipfile.ZipFile(wheel) as z:
        ep = z.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
        top = z.read(next(n for n in names if n.endswith("top_level.txt"))).decode()
    assert "cogagent = cogagent.cli:main" in ep
    assert top.split() == ["cogagent"]


def test_installed_wheel_imports_and_finds_its_data(wheel: Path, tmp_path: Path) -> None:
    unpacked = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(unpacked)
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(unpacked)!r})
        import json
        from importlib import resources
        from pathlib import Path

        import cogagent
        import cogagent.backends, cogagent.prompts, cogagent.grammars, cogagent.models
        root = Path({str(unpacked)!r})
        for mod in (cogagent, cogagent.backends, cogagent.prompts, cogagent.grammars,
                    cogagent.models):
            assert Path(mod.__file__).is_relative_to(root), mod.__file__
        files = resources.files("cogagent.sim.scenes")
        data = json.loads(files.joinpath("test_kitchen.json").read_text())
        assert Path(str(files)).is_relative_to(root), files
        from cogagent.sim.kitchen import KitchenSim
        from cogagent.sim.scene_file import shipped_scenes
        assert all(Path(p).is_relative_to(root) for p in shipped_scenes().values())
        env = KitchenSim()
        obs = env.reset("test_kitchen", seed=1)
        assert len(obs.receptacles) == len(data["receptacles"])
        res = env.step("move to " + data["receptacles"][0]["id"])
        assert res.success, res.error
        for pkg in ("backends", "prompts", "grammars", "models"):
            try:
                __import__(pkg)
            except ImportError:
                pass
            else:
                mod = sys.modules[pkg]
                assert not Path(mod.__file__ or "").is_relative_to(root), pkg
        print("ok", sorted(shipped_scenes()))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.strip() == ("ok ['heldout_kitchen', 'home_kitchen', 'test_kitchen', "
                                  "'train_kitchen']")
