"""Prints the folder of a CPU-only libtorch 2.15.0 for tch 0.27, making it first.

PyPI has no CPU-only torch for x86_64 and no libtorch archive; its torch wheel
is a CUDA build whose libtorch_cpu.so needs only libcudart and libcupti of the
CUDA libraries. So: download that wheel and the two small NVIDIA wheels, unpack
the headers, libtorch_cpu, libc10, libgomp and those two, and stand in for the
CUDA part with an empty libtorch.so. The result (about 500 MB) is cached under
the user's cache folder, so a second `make test` downloads nothing.
"""
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import zipfile

VERSION = "2.15.0"
WHEELS = [f"torch=={VERSION}", "nvidia-cuda-runtime==13.2.86.*", "nvidia-cuda-cupti==13.2.86.*"]
LIBS = {"libtorch_cpu.so", "libc10.so", "libgomp.so.1", "libcudart.so.13", "libcupti.so.13"}


def main() -> None:
    cache = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    target = cache / "moa-console" / f"libtorch-{VERSION}"
    if (target / "build-version").is_file():
        print(target)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        tmp = pathlib.Path(tmp)
        print(f"downloading torch {VERSION} from PyPI for libtorch (once)", file=sys.stderr)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
             "--no-deps", "-d", str(tmp / "wheels"), *WHEELS],
            check=True, stdout=sys.stderr,
        )
        out = tmp / "libtorch"
        (out / "lib").mkdir(parents=True)
        for wheel in (tmp / "wheels").glob("*.whl"):
            with zipfile.ZipFile(wheel) as z:
                for info in z.infolist():
                    name = info.filename
                    if name.startswith("torch/include/") and not name.endswith("/"):
                        dest = out / "include" / name[len("torch/include/"):]
                    elif name.rsplit("/", 1)[-1] in LIBS and "/lib/" in name:
                        dest = out / "lib" / name.rsplit("/", 1)[-1]
                    else:
                        continue
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    with z.open(info) as src, open(dest, "wb") as dst:
                        shutil.copyfileobj(src, dst)
        missing = [l for l in LIBS if not (out / "lib" / l).is_file()]
        if missing:
            sys.exit(f"libtorch: the wheels lack {', '.join(missing)}")
        # tch links libtorch; the real one pulls in libtorch_cuda and all of CUDA.
        stub = tmp / "stub.c"
        stub.write_text("/* libtorch.so stand-in: the CPU library is libtorch_cpu.so */\n")
        subprocess.run(["gcc", "-shared", "-o", str(out / "lib" / "libtorch.so"), str(stub)], check=True)
        (out / "build-version").write_text(VERSION + "\n")
        shutil.rmtree(target, ignore_errors=True)
        out.rename(target)
    print(target)


if __name__ == "__main__":
    main()
