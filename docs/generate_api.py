"""Write docs/api.md, the API reference, from the docstrings of torchlie's public modules.

    python docs/generate_api.py          # rewrite docs/api.md
    python docs/generate_api.py --check  # exit 1 if docs/api.md is out of date (the test suite runs this)
"""

import inspect
import pathlib
import sys

import torchlie

MODULES = ["so2", "so3", "se2", "se3", "sim3", "linalg", "kinematics", "nn"]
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
    lines += render_objects()
    return "\n".join(lines).rstrip() + "\n"


def _members(cls):
    """The public methods and properties a class defines itself, in definition order (and its constructor)."""
    for item, raw in cls.__dict__.items():
        if item.startswith("_") and item != "__init__":
            continue
        if isinstance(raw, property):
            yield item, f"`{item}` (property)", raw.__doc__
        elif isinstance(raw, (classmethod, staticmethod)) or inspect.isfunction(raw):
            obj = getattr(cls, item)
            sig = signature(obj).replace("self: 'G'", "self").replace("'G'", "'Self'")  # the TypeVar: this class
            yield item, f"`{item}{sig}`", obj.__doc__


def _bullet(head, doc):
    text = inspect.cleandoc(doc) if doc else "(no docstring)"
    return [f"- {head}: " + "\n".join(("  " + line) if line else "" for line in text.splitlines()).lstrip()]


def render_objects():
    """The object API: the base classes' members once, then each group class's own."""
    from torchlie import _objects

    body = inspect.cleandoc(_objects.__doc__).split("\n", 1)[1].strip()  # the summary line is the heading
    lines = ["## Object API: `torchlie.SO2`, `SO3`, `SE2`, `SE3`, `Sim3`", "", body, ""]
    for cls in (_objects.LieGroup, _objects.SOBase, _objects.SEBase):
        lines += [f"### `{cls.__name__}` (`torchlie._objects`)", "", inspect.cleandoc(cls.__doc__), ""]
        for _, head, doc in _members(cls):
            lines += _bullet(head, doc)
        lines.append("")
    for item in ("SO2", "SO3", "SE2", "SE3", "Sim3"):
        cls = getattr(torchlie, item)
        lines += [f"### `torchlie.{item}`", "", inspect.cleandoc(cls.__doc__), ""]
        own = [(name, head, doc) for name, head, doc in _members(cls) if name not in _objects._STATIC]
        for _, head, doc in own:
            lines += _bullet(head, doc)
        mod = cls.functional.__name__.split(".")[-1]
        static = ", ".join(f"`{name}` = `{mod}.{name}`" for name in _objects._STATIC if name in cls.__dict__)
        lines += [f"- static: {static}", ""]
    return lines


if __name__ == "__main__":
    text = render()
    if "--check" in sys.argv:
        sys.exit(0 if OUT.exists() and OUT.read_text() == text else 1)
    OUT.write_text(text)
    print(f"wrote {OUT}")
