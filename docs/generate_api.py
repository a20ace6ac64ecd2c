"""Write docs/api.md, the API reference, from the docstrings of torchlie's public modules.

    python docs/generate_api.py          # rewrite docs/api.md
    python docs/generate_api.py --check  # exit 1 if docs/api.md is out of date (the test suite runs this)
"""

import inspect
import pathlib
import sys

import torchlie

MODULES = ["so2", "so3", "se2", "se3", "linalg", "kinematics", "nn"]
OUT = pathlib.Path(__file__).resolve().parent / "api.md"


def signature(obj):
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return "(...)"


def render():
    lines = ["# torchlie API reference", "",
             "Generated from the docstrings by `python docs/generate_api.py`; conventions are in the README.", "",
             "Top level: `torchlie.set_checks(enabled)`, `torchlie.get_checks()`, `torchlie.__version__`, and the",
             "backend selection below.", "", "## Backends", ""]
    for item in ("get_backend", "set_backend", "use_backend", "cpp_available", "cpp_status"):
        obj = getattr(torchlie, item)
        lines += [f"### `torchlie.{item}{signature(obj)}`", "", inspect.getdoc(obj) or "(no docstring)", ""]
    for name in MODULES:
        mod = getattr(torchlie, name)
        lines += [f"## `torchlie.{name}`", "", inspect.cleandoc(mod.__doc__ or ""), ""]
        for item in mod.__all__:
            obj = getattr(mod, item)
            lines.append(f"### `{name}.{item}{signature(obj) if callable(obj) else ''}`")
            lines.append("")
            doc = inspect.getdoc(obj)
            lines.append(doc if doc else "(no docstring)")
            lines.append("")
            if inspect.isclass(obj):
                for meth in ("forward", "jacobian"):
                    m = obj.__dict__.get(meth)
                    if m is not None and m.__doc__:
                        lines += [f"- `{meth}{signature(m)}`: {inspect.cleandoc(m.__doc__)}", ""]
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    text = render()
    if "--check" in sys.argv:
        sys.exit(0 if OUT.exists() and OUT.read_text() == text else 1)
    OUT.write_text(text)
    print(f"wrote {OUT}")
