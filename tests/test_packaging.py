"""The URDF is found from a non-editable wheel installed in a fresh virtual environment."""

import shutil
import subprocess
import sys
import sysconfig
import textwrap
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    for name in ("setup.cfg", "pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for name in ("gym_uav_formation", "assets", "policies"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(src)],
        check=True, capture_output=True, text=True,
    )
    (whl,) = out.glob("gym_uav_formation-*.whl")
    return whl


def test_wheel_contains_the_urdf(wheel):
    import zipfile

    names = zipfile.ZipFile(wheel).namelist()
    assert "gym_uav_formation/assets/urdf/cf2x.urdf" in names
    assert "policies/__init__.py" in names
    assert not any(n.startswith(("tests/", "assets/")) for n in names)


def test_installed_wheel_builds_a_world(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], text=True).strip())
    # Install only our wheel (no network); borrow the already-installed third-party
    # dependencies through a .pth path entry, which adds them without running their .pth hooks,
    # so this checkout's editable install is not visible.
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "-q", str(wheel)],
                   check=True, capture_output=True, text=True)
    (site / "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    script = textwrap.dedent(
        f"""
        import gym_uav_formation, pathlib
        from gym_uav_formation.sim import World
        pkg = pathlib.Path(gym_uav_formation.__file__).resolve()
        assert pkg.is_relative_to(pathlib.Path({str(site)!r}).resolve()), pkg
        w = World(2, obstacles="low", seed=0)
        assert w.params.urdf.resolve().is_relative_to(pathlib.Path({str(site)!r}).resolve()), w.params.urdf
        s = w.step(w.state.pos)
        w.close()
        print("ok", w.params.urdf)
        """
    )
    res = subprocess.run([str(py), "-c", script], cwd=tmp_path, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("ok")
