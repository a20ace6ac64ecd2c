"""The build of the C++ backend cannot wedge an import, and repairs itself (torchlie/_cpp.py, "Build").

Each fault is staged in a copy of one build directory and checked in fresh interpreters, each ending in
a working import within a bounded time. The copy is of the library this test process loaded (its objects
included) where the compiler command it was built with can be shadowed; otherwise one build made here.
Either way a repair is a relink, not a compile.

The compiler is a wrapper (`_WRAPPER`) around the real one, named as the build's compiler and first on
PATH (or CXX), so that ninja sees the same commands: TORCHLIE_TEST_CXX=sleep makes the link step sleep
(a build in progress, to kill or interrupt), =garbage makes it write a library that does not load, =fail
makes every compile and link step fail with an error line.
"""

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import torchlie as tl
from torchlie import _cpp

IMPORT_TIMEOUT = 300  # seconds: an import that takes longer has hung
PROBE = textwrap.dedent("""
    import warnings
    warnings.simplefilter("always")
    import torch, torchlie as tl
    R = tl.so3.exp(torch.tensor([[0.0, 0.0, 3.0]]))
    assert abs(tl.so3.log(R)[0, 2].item() - 3.0) < 1e-6
    print("BACKEND", tl.get_backend(), tl.cpp_available())
    print("STATUS", tl.cpp_status())
""")
_WRAPPER = """#!/bin/sh
# the real compiler, except as TORCHLIE_TEST_CXX says (tests/test_build.py)
case " $* " in
  *" -shared "*) step=link ;;
  *" -c "*) step=compile ;;
  *) exec {real} "$@" ;;
esac
case "$TORCHLIE_TEST_CXX" in
  fail) echo "$step.cpp:1:1: error: this compiler is switched off for the test" >&2; exit 1 ;;
  sleep) if [ $step = link ]; then echo $$ > "$TORCHLIE_TEST_MARK"; sleep 300; fi ;;
  garbage) if [ $step = link ]; then {real} "$@" || exit $?; echo garbage > torchlie_ext.so; exit 0; fi ;;
esac
exec {real} "$@"
"""


def _ninja_cxx(d: Path) -> str:
    for line in (d / "build" / "build.ninja").read_text(encoding="utf-8").splitlines():
        if line.startswith("cxx = "):
            return line[len("cxx = "):].strip()
    return ""


class Build:
    """A built directory to copy, and the environment that builds in a copy with the same commands."""

    def __init__(self, root: Path, tag: str, env: dict):
        self.root, self.tag, self.env = root, tag, env

    def copy(self, root: Path) -> Path:
        """A copy of the build directory (objects, library, BUILT) under ``root``; returns the copy."""
        shutil.copytree(self.root / self.tag, root / self.tag, ignore=shutil.ignore_patterns("lock"))
        return root / self.tag

    def run(self, root: Path, extra=None, code=PROBE, args=None, **kw) -> subprocess.CompletedProcess:
        env = dict(self.env, TORCHLIE_BUILD_DIR=str(root), **(extra or {}))
        cmd = [sys.executable] + (args or ["-c", code])
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=IMPORT_TIMEOUT, **kw)

    def popen(self, root: Path, extra=None) -> subprocess.Popen:
        env = dict(self.env, TORCHLIE_BUILD_DIR=str(root), **(extra or {}))
        return subprocess.Popen([sys.executable, "-c", PROBE], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("TORCHLIE_BACKEND", "TORCHLIE_NO_EXT", "TORCHLIE_TEST_", "TORCHLIE_BUILD"))}
    return env


def _wrapper(bin_dir: Path, name: str, real: str) -> Path:
    bin_dir.mkdir(parents=True, exist_ok=True)
    path = bin_dir / name
    path.write_text(_WRAPPER.format(real=real), encoding="utf-8")
    path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return path


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("build")
    env = _clean_env()
    here = Path(str(_cpp._STATE["dir"])) if tl.cpp_available() else None
    cxx = _ninja_cxx(here) if here is not None else ""
    if cxx and "/" not in cxx and shutil.which(cxx):
        # shadow the compiler this process's library was built with: a copy of it relinks with it
        _wrapper(tmp / "bin", cxx, shutil.which(cxx))
        env["PATH"] = f"{tmp / 'bin'}{os.pathsep}{env.get('PATH', '')}"
        b = Build(tmp / "base", here.name, env)
        shutil.copytree(here, b.root / b.tag, ignore=shutil.ignore_patterns("lock"))
        # relink once with this environment's ninja: a library built by another ninja (a log format it
        # does not read) would otherwise make every staged repair below a full rebuild, not a relink
        _relink_needed(b.root / b.tag)
        _on_cpp(b.run(b.root))
        return b
    real = shutil.which(os.environ.get("CXX", "c++"))
    if real is None:
        pytest.skip("no C++ compiler")
    env["CXX"] = str(_wrapper(tmp / "bin", "c++", real))
    b = Build(tmp / "base", "", env)
    p = b.run(b.root, args=["-m", "torchlie.build"], timeout=None)
    assert p.returncode == 0, p.stderr
    b.tag = next(b.root.iterdir()).name
    return b


def _on_cpp(p: subprocess.CompletedProcess) -> None:
    assert p.returncode == 0, p.stderr[-4000:]
    assert "BACKEND cpp True" in p.stdout, p.stderr[-4000:]


def _library(d: Path) -> Path:
    return d / json.loads((d / "BUILT").read_text(encoding="utf-8"))["library"]


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = IMPORT_TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not (path.is_file() and path.read_text().strip()):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the build never reached its link step"
        time.sleep(0.1)


def _children(pid: int, comm: str):
    """Pids of the direct children of ``pid`` named ``comm``."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)
                name = fields[0].split("(", 1)[1]
                ppid = int(fields[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == pid and name == comm:
                out.append(int(entry.name))
    return out


def _relink_needed(d: Path) -> None:
    """A build directory whose library and record are gone (what an interrupted first link leaves)."""
    _library(d).unlink()
    (d / "BUILT").unlink()


# --------------------------------------------------------------------------------------------------
# killed and interrupted builds
# --------------------------------------------------------------------------------------------------
def test_killed_build_neither_hangs_nor_blocks_the_next_import(build, tmp_path):
    d = build.copy(tmp_path)
    _relink_needed(d)
    mark = tmp_path / "linking"
    a = build.popen(tmp_path, {"TORCHLIE_TEST_CXX": "sleep", "TORCHLIE_TEST_MARK": str(mark)})
    try:
        _wait_for(mark, a)
        # a second import waits for the build at most TORCHLIE_BUILD_TIMEOUT, then uses Python
        t0 = time.monotonic()
        b = build.run(tmp_path, {"TORCHLIE_BUILD_TIMEOUT": "1"})
        assert b.returncode == 0, b.stderr
        assert "BACKEND python False" in b.stdout
        assert f"pid {a.pid}" in b.stderr and f"delete {d}" in b.stderr and "TORCHLIE_BUILD_TIMEOUT" in b.stderr
        assert time.monotonic() - t0 < IMPORT_TIMEOUT
    finally:
        os.killpg(a.pid, signal.SIGKILL)
        a.communicate()
    assert (d / "build" / "lock").exists()  # cpp_extension's lock, left by the killed build
    c = build.run(tmp_path)
    _on_cpp(c)
    assert not (d / "build" / "lock").exists() and not (d / "FAILED").exists()


def test_ctrl_c_during_the_build_raises_keyboardinterrupt_and_records_no_failure(build, tmp_path):
    d = build.copy(tmp_path)
    _relink_needed(d)
    for target in ("group", "ninja"):  # Ctrl-C in a terminal; SIGINT to ninja alone (it exits first)
        mark = tmp_path / f"linking-{target}"
        a = build.popen(tmp_path, {"TORCHLIE_TEST_CXX": "sleep", "TORCHLIE_TEST_MARK": str(mark)})
        try:
            _wait_for(mark, a)
            if target == "group":
                os.killpg(a.pid, signal.SIGINT)
            else:
                (ninja,) = _children(a.pid, "ninja")
                os.kill(ninja, signal.SIGINT)
            _, err = a.communicate(timeout=IMPORT_TIMEOUT)
        finally:
            if a.poll() is None:
                os.killpg(a.pid, signal.SIGKILL)
                a.communicate()
        assert a.returncode != 0 and "KeyboardInterrupt" in err, (target, err[-3000:])
        assert not (d / "FAILED").exists() and not (d / "BUILT").exists(), target
    _on_cpp(build.run(tmp_path))
    assert (d / "BUILT").is_file()


# --------------------------------------------------------------------------------------------------
# damaged libraries: each is relinked, never dlopened (a truncated one would crash with SIGBUS)
# --------------------------------------------------------------------------------------------------
def _damage(lib: Path, how: str) -> None:
    data = lib.read_bytes()
    if how == "truncated":
        lib.write_bytes(data[: len(data) // 2])
    elif how == "garbage":
        lib.write_bytes(bytes(len(data)))  # the same size, not the same bytes
    elif how == "missing":
        lib.unlink()
    elif how == "empty":
        lib.write_bytes(b"")


@pytest.mark.parametrize("how", ["truncated", "garbage", "missing", "empty"])
def test_damaged_library_is_rebuilt_and_loaded(build, tmp_path, how):
    d = build.copy(tmp_path)
    built = (d / "BUILT").read_text(encoding="utf-8")
    _damage(_library(d), how)
    p = build.run(tmp_path)
    assert p.returncode == 0, (p.returncode, p.stderr[-4000:])  # not 135 / -7 (SIGBUS)
    _on_cpp(p)
    assert "rebuilding" in p.stderr
    assert json.loads((d / "BUILT").read_text())["sha256"] == json.loads(built)["sha256"]


def test_library_that_passes_the_check_but_does_not_load_is_rebuilt_once(build, tmp_path):
    d = build.copy(tmp_path)
    lib = _library(d)
    lib.write_bytes(b"not a shared library")
    record = json.loads((d / "BUILT").read_text())
    record.update(size=lib.stat().st_size, sha256=_cpp._sha256(lib))
    (d / "BUILT").write_text(json.dumps(record))
    p = build.run(tmp_path)
    _on_cpp(p)
    assert "does not load" in p.stderr and "rebuilding" in p.stderr


def test_library_that_never_loads_falls_back_naming_the_cause_and_the_remedy(build, tmp_path):
    d = build.copy(tmp_path)
    _relink_needed(d)
    p = build.run(tmp_path, {"TORCHLIE_TEST_CXX": "garbage"})
    assert p.returncode == 0, p.stderr
    assert "BACKEND python False" in p.stdout
    assert "does not load, after one rebuild" in p.stderr and "python -m torchlie.build --clean" in p.stderr
    assert p.stderr.count("compiling the C++ backend") == 2  # built, and rebuilt once
    assert (d / "FAILED").is_file() and not (d / "BUILT").exists()


# --------------------------------------------------------------------------------------------------
# where the build lives
# --------------------------------------------------------------------------------------------------
def test_moved_build_directory_loads_without_a_rebuild(build, tmp_path):
    d = build.copy(tmp_path / "first")
    assert str(tmp_path) not in (d / "BUILT").read_text()  # nothing absolute in the record
    moved = tmp_path / "elsewhere" / d.name
    moved.parent.mkdir()
    shutil.move(str(d), str(moved))
    lib = _library(moved)
    before = lib.stat().st_mtime_ns
    p = build.run(moved.parent)
    _on_cpp(p)
    assert "compiling" not in p.stderr and "rebuilding" not in p.stderr
    assert str(lib) in p.stdout and lib.stat().st_mtime_ns == before


def test_default_build_directory_is_the_user_cache(build, tmp_path):
    cache = tmp_path / "xdg"
    build.copy(cache / "torchlie")
    package = Path(tl.__file__).parent
    listing = sorted(p.name for p in package.iterdir())
    env = dict(build.env, XDG_CACHE_HOME=str(cache))
    p = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                       timeout=IMPORT_TIMEOUT)
    _on_cpp(p)
    assert f"loaded from {cache / 'torchlie'}" in p.stdout
    assert sorted(p.name for p in package.iterdir()) == listing  # nothing written beside the package
    home = tmp_path / "home"
    env = dict(build.env, HOME=str(home))
    env.pop("XDG_CACHE_HOME", None)
    code = "from torchlie import _cpp; print(_cpp.build_root())"
    p = subprocess.run([sys.executable, "-c", code], env=dict(env, TORCHLIE_NO_EXT="1"), capture_output=True,
                       text=True, timeout=IMPORT_TIMEOUT)
    assert p.stdout.strip() == str(home / ".cache" / "torchlie"), p.stderr


# --------------------------------------------------------------------------------------------------
# failed builds
# --------------------------------------------------------------------------------------------------
def test_no_compiler_falls_back_quoting_the_error_and_retries_with_a_compiler(build, tmp_path):
    d = build.copy(tmp_path)
    _relink_needed(d)
    missing = {"CXX": str(tmp_path / "no-such-dir" / "c++")}
    p = build.run(tmp_path, missing)
    assert p.returncode == 0 and "BACKEND python False" in p.stdout, p.stderr
    assert f"{missing['CXX']}: not found" in p.stderr  # the first error line, quoted
    assert str(d / "FAILED") in p.stderr and "python -m torchlie.build --clean" in p.stderr
    log = (d / "FAILED").read_text()
    assert "ninja: build stopped" in log  # the whole log is kept
    stamp = (d / "FAILED").stat().st_mtime_ns
    p = build.run(tmp_path, missing)  # the same compiler: not tried again
    assert "BACKEND python False" in p.stdout and "earlier build with this compiler failed" in p.stderr
    assert "compiling" not in p.stderr and (d / "FAILED").stat().st_mtime_ns == stamp
    p = build.run(tmp_path)  # the compiler is back: the next import builds
    _on_cpp(p)
    assert "compiling" in p.stderr and not (d / "FAILED").exists()


def test_build_command_retries_a_failed_build_and_clean_starts_over(build, tmp_path):
    d = build.copy(tmp_path)
    _relink_needed(d)
    p = build.run(tmp_path, {"TORCHLIE_TEST_CXX": "fail"})
    assert "BACKEND python False" in p.stdout and "error: this compiler is switched off" in p.stderr
    p = build.run(tmp_path, args=["-m", "torchlie.build"])  # the same compiler, retried
    assert p.returncode == 0, p.stderr
    assert str(d / "build" / "torchlie_ext.so") in p.stdout and "kernels: CPU yes, CUDA " in p.stdout
    assert (d / "BUILT").is_file() and not (d / "FAILED").exists()
    p = build.run(tmp_path, {"TORCHLIE_TEST_CXX": "fail"}, args=["-m", "torchlie.build", "--clean"])
    assert p.returncode == 1 and "error: this compiler is switched off" in p.stderr
    assert not list((d / "build").glob("*.o")) and not (d / "BUILT").exists()  # cleaned, then failed


@pytest.mark.parametrize("features, no_avx512, simd", [
    (["sse2"], "", []),
    (["avx2"], "", []),  # AVX2 without FMA: the packs stay SSE's
    (["avx2", "fma"], "", ["-mavx2", "-mfma"]),
    (["avx2", "fma", "avx512f", "avx512dq", "avx512vl"], "", ["-mavx2", "-mfma"]),  # no BW: 256-bit packs
    (["avx2", "fma", "avx512f", "avx512dq", "avx512vl", "avx512bw"], "",
     ["-mavx2", "-mfma", "-mavx512f", "-mavx512dq", "-mavx512vl", "-mavx512bw"]),
    (["avx2", "fma", "avx512f", "avx512dq", "avx512vl", "avx512bw"], "1", ["-mavx2", "-mfma"]),
    (["avx2", "fma", "avx512f", "avx512dq", "avx512vl", "avx512bw"], "off",
     ["-mavx2", "-mfma", "-mavx512f", "-mavx512dq", "-mavx512vl", "-mavx512bw"]),
])
def test_simd_flags_follow_the_cpu_and_name_the_build_directory(monkeypatch, features, no_avx512, simd):
    # the packs' width is the CPU's (AVX-512 F, DQ, VL and BW all four, else AVX2 with FMA, else SSE), unless
    # TORCHLIE_NO_AVX512 is set; the flags are hashed into the build directory's name, so a home directory
    # shared by machines of different CPUs holds one build for each
    monkeypatch.setenv("TORCHLIE_NO_AVX512", no_avx512)
    monkeypatch.setattr(_cpp, "_cpu_features", lambda: features)
    flags = _cpp._cflags()
    assert flags[:len(_cpp._CFLAGS)] == list(_cpp._CFLAGS)
    assert flags[len(_cpp._CFLAGS):] == simd
    this = _cpp.build_dir(cuda=False)
    dirs = {}  # the build directory of each width's CPU
    for width, cpu in (("sse", ["sse2"]), ("avx2", ["avx2", "fma"]),
                       ("avx512", ["avx2", "fma", "avx512f", "avx512dq", "avx512vl", "avx512bw"])):
        monkeypatch.setattr(_cpp, "_cpu_features", lambda cpu=cpu: cpu)
        monkeypatch.setenv("TORCHLIE_NO_AVX512", "")
        dirs[width] = _cpp.build_dir(cuda=False)
    assert len(set(dirs.values())) == 3
    assert this == dirs["avx512" if "-mavx512f" in simd else "avx2" if simd else "sse"]


def test_cpu_features_are_the_flags_line_of_proc_cpuinfo():
    if not os.path.exists("/proc/cpuinfo"):
        pytest.skip("no /proc/cpuinfo")
    with open("/proc/cpuinfo", encoding="utf-8") as f:
        line = next((line for line in f if line.startswith("flags")), None)
    if line is None:
        pytest.skip("/proc/cpuinfo lists no flags (not x86)")
    features = _cpp._cpu_features()
    assert features == line.split(":", 1)[1].split() and features and "flags" not in features and ":" not in features
