"""Shared by the examples: quick mode, output folder, progress bars."""

import argparse
import os
import pathlib

QUICK_ENV = "TORCHLIE_EXAMPLES_QUICK"


def parser(description: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--quick", action="store_true", default=os.environ.get(QUICK_ENV) == "1",
                    help=f"fewer steps (same code path), as CI runs it; also set by {QUICK_ENV}=1")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent / "output"),
                    help="folder for the PNG plots")
    return ap


def progress(iterable, **kw):
    try:
        from tqdm import tqdm
    except ImportError:  # progress bars are optional
        return iterable
    return tqdm(iterable, mininterval=0.5, **kw)


def savefig(fig, out: str, name: str) -> str:
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, name)
    fig.savefig(path, dpi=110)
    return path


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
