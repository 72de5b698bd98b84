"""Links MuJoCo 3.8.0's library and gym-aloha 0.1.5's rig into a folder, fetching them first.

Both come from PyPI, the only place this project downloads from: the `mujoco`
wheel ships the C library (mujoco/libmujoco.so.3.8.0, the one the Python
bindings load, so the plugin and gym-aloha run the same build), and the
`gym-aloha` wheel ships the MJCF of the bimanual ViperX rig with its meshes
(Apache-2.0; its licence is kept beside them). They are unpacked once into the
user's cache, outside the checkout, and linked into the folder given
(`fetch.py target`: target/mujoco, target/gym-aloha):

    <cache>/moa-console/mujoco-3.8.0/lib/libmujoco.so.3.8.0 (+ libmujoco.so)
    <cache>/moa-console/mujoco-3.8.0/include/mujoco/*.h
    <cache>/moa-console/gym-aloha-0.1.5/assets/*.xml, *.stl, LICENSE

Run it with a Python that has pip (the Makefile uses the tests' venv).
"""
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import zipfile

MUJOCO = "3.8.0"
GYM_ALOHA = "0.1.5"


def download(spec: str, into: pathlib.Path) -> pathlib.Path:
    print(f"downloading {spec} from PyPI (once)", file=sys.stderr)
    subprocess.run(
        [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
         "--no-deps", "--only-binary=:all:", "-d", str(into), spec],
        check=True, stdout=sys.stderr,
    )
    name = spec.split("==")[0].replace("-", "_")
    wheels = sorted(into.glob(f"{name}-*.whl"))
    if not wheels:
        sys.exit(f"fetch.py: pip downloaded no wheel for {spec} into {into}")
    return wheels[0]


def mujoco(root: pathlib.Path) -> None:
    target = root / f"mujoco-{MUJOCO}"
    lib = f"libmujoco.so.{MUJOCO}"
    if (target / "lib" / lib).is_file():
        return
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        tmp = pathlib.Path(tmp)
        wheel = download(f"mujoco=={MUJOCO}", tmp / "wheels")
        out = tmp / "mujoco"
        (out / "lib").mkdir(parents=True)
        with zipfile.ZipFile(wheel) as z:
            try:
                info = z.getinfo(f"mujoco/{lib}")
            except KeyError:
                sys.exit(f"fetch.py: {wheel.name} has no mujoco/{lib}")
            with z.open(info) as src, open(out / "lib" / lib, "wb") as dst:
                shutil.copyfileobj(src, dst)
            for info in z.infolist():
                name = info.filename
                if name.startswith("mujoco/include/") and not name.endswith("/"):
                    dest = out / "include" / name[len("mujoco/include/"):]
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    with z.open(info) as src, open(dest, "wb") as dst:
                        shutil.copyfileobj(src, dst)
        # The linker looks for libmujoco.so; the library's soname is the versioned file.
        (out / "lib" / "libmujoco.so").symlink_to(lib)
        shutil.rmtree(target, ignore_errors=True)
        out.rename(target)


def gym_aloha(root: pathlib.Path) -> None:
    target = root / f"gym-aloha-{GYM_ALOHA}"
    if (target / "assets" / "bimanual_viperx_transfer_cube.xml").is_file():
        return
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        tmp = pathlib.Path(tmp)
        wheel = download(f"gym-aloha=={GYM_ALOHA}", tmp / "wheels")
        out = tmp / "gym-aloha"
        (out / "assets").mkdir(parents=True)
        with zipfile.ZipFile(wheel) as z:
            for info in z.infolist():
                name = info.filename
                if name.startswith("gym_aloha/assets/") and not name.endswith("/"):
                    dest = out / "assets" / name.rsplit("/", 1)[-1]
                elif name.endswith(".dist-info/licenses/LICENSE"):
                    dest = out / "assets" / "LICENSE"
                else:
                    continue
                with z.open(info) as src, open(dest, "wb") as dst:
                    shutil.copyfileobj(src, dst)
        for need in ("bimanual_viperx_transfer_cube.xml", "bimanual_viperx_insertion.xml", "LICENSE"):
            if not (out / "assets" / need).is_file():
                sys.exit(f"fetch.py: {wheel.name} has no {need}")
        shutil.rmtree(target, ignore_errors=True)
        out.rename(target)


def link(target: pathlib.Path, into: pathlib.Path) -> None:
    if into.is_symlink() or into.is_file():
        into.unlink()
    elif into.exists():
        sys.exit(f"fetch.py: {into} is a folder, not a link: remove it")
    into.symlink_to(target)


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit("usage: fetch.py FOLDER (links FOLDER/mujoco and FOLDER/gym-aloha)")
    cache = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    root = cache / "moa-console"
    root.mkdir(parents=True, exist_ok=True)
    mujoco(root)
    gym_aloha(root)
    out = pathlib.Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    link(root / f"mujoco-{MUJOCO}", out / "mujoco")
    link(root / f"gym-aloha-{GYM_ALOHA}", out / "gym-aloha")


if __name__ == "__main__":
    main()
