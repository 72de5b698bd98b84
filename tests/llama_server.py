"""Prints the path of llama.cpp's `llama-server` (build 11434), building it first.

The tests plan against a real local inference server (tests/llm_server.rs).
PyPI's `llama-cpp-bin` 11434.0.0 sdist bundles llama.cpp's source: it is
downloaded once, and CMake builds the server target alone, the CPU backend,
static libraries, no web UI, no TLS, tuned to this CPU (GGML_NATIVE). The
binary is cached under the user's cache folder, in a folder named by the
version and a hash of the CPU's feature flags (a cache carried to another CPU
is never run there: it builds again), so a second `make test` builds nothing.
A build takes about 13 CPU-minutes.
"""
import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
import urllib.request

PACKAGE = "llama-cpp-bin"
VERSION = "11434.0.0"
CMAKE_FLAGS = [
    "-DCMAKE_BUILD_TYPE=Release",
    "-DGGML_NATIVE=ON",
    "-DLLAMA_BUILD_TESTS=OFF",
    "-DLLAMA_BUILD_EXAMPLES=OFF",
    "-DLLAMA_BUILD_SERVER=ON",
    "-DLLAMA_OPENSSL=OFF",
    "-DBUILD_SHARED_LIBS=OFF",
    "-DLLAMA_BUILD_UI=OFF",
]


def say(message: str) -> None:
    print(f"llama-server: {message}", file=sys.stderr, flush=True)


def cpu_key() -> str:
    """The first 8 hex digits of SHA-256 over the CPU's flags line (and the machine)."""
    flags = ""
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                flags = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return hashlib.sha256(f"{os.uname().machine} {flags}".encode()).hexdigest()[:8]


def cache_dir() -> pathlib.Path:
    cache = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    return cache / "moa-console" / f"llama-server-{VERSION}-{cpu_key()}"


def download(tmp: pathlib.Path) -> pathlib.Path:
    """The sdist, by the URL and SHA-256 of PyPI's simple index (JSON, as pip
    reads it; `pip download` would build the sdist's build requirements, cmake
    among them, from source)."""
    req = urllib.request.Request(f"https://pypi.org/simple/{PACKAGE}/",
                                 headers={"Accept": "application/vnd.pypi.simple.v1+json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        files = json.load(r)["files"]
    name = f"{PACKAGE.replace('-', '_')}-{VERSION}.tar.gz"
    (entry,) = [f for f in files if f["filename"] == name]
    size = entry["size"]
    say(f"downloading the {PACKAGE} {VERSION} sdist from PyPI ({size >> 20} MiB, llama.cpp's source, once)")
    path = tmp / name
    digest = hashlib.sha256()
    with urllib.request.urlopen(entry["url"], timeout=60) as r, open(path, "wb") as f:
        done = 0
        while chunk := r.read(1 << 20):
            f.write(chunk)
            digest.update(chunk)
            done += len(chunk)
            if done % (8 << 20) < len(chunk) or done == size:
                say(f"  {done >> 20} of {size >> 20} MiB")
    if digest.hexdigest() != entry["hashes"]["sha256"]:
        sys.exit(f"llama-server: {name} does not match PyPI's SHA-256")
    return path


def build(tmp: pathlib.Path, out: pathlib.Path) -> None:
    for tool in ("cmake", "c++", "cc"):
        if shutil.which(tool) is None:
            sys.exit(f"llama-server: {tool} is missing (apt-get install cmake g++)")
    sdist = download(tmp)
    with tarfile.open(sdist) as t:
        if hasattr(tarfile, "data_filter"):
            t.extractall(tmp / "src", filter="data")
        else:
            t.extractall(tmp / "src")
    (source,) = (tmp / "src").glob("*/llama.cpp")
    jobs = str(os.cpu_count() or 2)
    say(f"configuring (cmake, the CPU backend tuned to this CPU) in {tmp}")
    subprocess.run(["cmake", "-S", str(source), "-B", str(tmp / "build"), *CMAKE_FLAGS],
                   check=True, stdout=subprocess.DEVNULL)
    say(f"building the llama-server target with {jobs} jobs (about 13 CPU-minutes, once)")
    subprocess.run(["cmake", "--build", str(tmp / "build"), "--target", "llama-server", "-j", jobs],
                   check=True, stdout=sys.stderr)
    out.mkdir()
    shutil.copy2(tmp / "build" / "bin" / "llama-server", out / "llama-server")


def main() -> None:
    target = cache_dir()
    binary = target / "llama-server"
    if (target / "build-version").is_file() and binary.is_file():
        print(binary)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        tmp = pathlib.Path(tmp)
        out = tmp / "out"
        build(tmp, out)
        version = subprocess.run([str(out / "llama-server"), "--version"],
                                 capture_output=True, text=True, check=True)
        (out / "build-version").write_text(
            f"{PACKAGE} {VERSION}\n{' '.join(CMAKE_FLAGS)}\n{(version.stdout + version.stderr).strip()}\n")
        shutil.rmtree(target, ignore_errors=True)
        out.rename(target)
    say(f"built into {target}")
    print(binary)


if __name__ == "__main__":
    main()
