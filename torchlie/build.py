"""``python -m torchlie.build [--clean]``: build the C++ backend now, and say where it is.

Builds (or relinks, or just verifies) the library in this torch's build directory, as the first import
would, but retries a build that failed before even with the same compiler. ``--clean`` deletes that
build directory's contents first (objects, library, BUILT/FAILED markers), then builds from scratch.
Prints the library's path and which kernels it has; the exit status is 1 if the backend is not
available (the reason goes to stderr). torchlie/_cpp.py describes the build directory.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from typing import Optional, Sequence


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchlie.build", description=__doc__.splitlines()[0])
    parser.add_argument("--clean", action="store_true", help="delete the build directory's contents first")
    args = parser.parse_args(argv)

    from torchlie import _cpp

    if not _cpp._STATE["deferred"]:
        # imported some other way than `python -m torchlie.build` (which the package import recognises and
        # leaves the build to us): run that, in a fresh interpreter that has loaded nothing yet
        env = dict(os.environ, _TORCHLIE_BUILD_COMMAND="1")
        cmd = [sys.executable, "-m", "torchlie.build"] + (["--clean"] if args.clean else [])
        return subprocess.run(cmd, env=env).returncode
    try:
        _cpp.activate(force=True, clean=args.clean)
    except _cpp._Unavailable:
        sys.stderr.write(f"torchlie: the C++ backend is {_cpp.cpp_status()}\n")
        return 1
    cuda = "yes" if _cpp._STATE["cuda"] else "no"
    print(f"torchlie: the C++ backend is built and loads: {_cpp._STATE['path']}")
    print(f"  build directory: {_cpp._STATE['dir']}")
    print(f"  kernels: CPU yes, CUDA {cuda}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
