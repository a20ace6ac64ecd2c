"""Docs stay true: the API reference is regenerated from the docstrings, every public function has one, and
every citation of docs/theory.md (the maths reference) names an equation it has."""

import pathlib
import re
import subprocess
import sys

import pytest

import torchlie as tl

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_api_reference_is_up_to_date():
    out = subprocess.run([sys.executable, str(ROOT / "docs" / "generate_api.py"), "--check"], capture_output=True)
    assert out.returncode == 0, "docs/api.md is stale: run python docs/generate_api.py"


@pytest.mark.parametrize("mod", [tl.so2, tl.so3, tl.se2, tl.se3, tl.linalg, tl.nn, tl.kinematics])
def test_every_public_function_has_a_docstring(mod):
    for name in mod.__all__:
        doc = getattr(mod, name).__doc__
        assert doc and len(doc.strip()) > 10, f"{mod.__name__}.{name}"


@pytest.mark.parametrize("mod", [tl.so2, tl.so3, tl.se2, tl.se3])
def test_group_docstrings_state_shapes(mod):
    for name in mod.__all__:
        assert "(" in getattr(mod, name).__doc__ and ")" in getattr(mod, name).__doc__, f"{mod.__name__}.{name}"


# ------------------------------------------------------------------------------------------------
# docs/theory.md, the maths reference the code cites as "docs/theory.md eq. N"
# ------------------------------------------------------------------------------------------------
THEORY = ROOT / "docs" / "theory.md"
_LABEL = re.compile(r"\(eq\. (\d+[a-z]?)\)\s*$")
# "theory.md eq. 4", "theory.md, eq. 10", "theory.md eqs. 29-32", "theory.md eqs. 12, 13 and 14"; the
# citation may wrap onto the next comment line ("#", "//", "*")
_CITATION = re.compile(
    r"theory\.md,?[\s#/*(]*(eqs?)\.\s?(\d+[a-z]?)((?:\s*(?:-|–|,|&|and)\s*\d+[a-z]?)*)"
)
_NEXT = re.compile(r"\s*(-|–|,|&|and)\s*(\d+[a-z]?)")
# where citations may appear: (folder, glob)
_CITING = [("torchlie", "**/*.py"), ("csrc", "*"), (".", "README.md"), ("examples", "*.py"),
           ("benchmarks", "*.py"), ("tests", "*.py")]


def _theory_labels():
    """Labels (eq. N) at the end of a line inside the fenced blocks of docs/theory.md, with their lines."""
    labels, fenced = [], False
    for i, line in enumerate(THEORY.read_text(encoding="utf-8").splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        m = _LABEL.search(line) if fenced else None
        if m:
            labels.append((m.group(1), i))
    return labels


def _base(label):
    return int(re.match(r"\d+", label).group())


def _cited(match):
    """The labels one citation names; a range N-M names every whole number between, too."""
    first = match.group(2)
    if match.group(1) == "eq":
        return [first]
    out, prev = [first], first
    for sep, label in _NEXT.findall(match.group(3)):
        if sep in "-–":
            out += [str(n) for n in range(_base(prev) + 1, _base(label))]
        out.append(label)
        prev = label
    return out


def _citations():
    found = []
    for folder, pattern in _CITING:
        for path in sorted((ROOT / folder).glob(pattern)):
            if not path.is_file() or "__pycache__" in path.parts:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                continue
            for m in _CITATION.finditer(text):
                where = f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}"
                found += [(label, where, m.group(0)) for label in _cited(m)]
    return found


def test_theory_labels_are_unique_and_every_fixed_number_is_there():
    labels = _theory_labels()
    names = [name for name, _ in labels]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    assert not duplicates, f"docs/theory.md labels used twice: {duplicates}"
    # eqs. 1-48 were numbered in advance (code cites them); each has a plain label (eq. N)
    missing = [n for n in range(1, 49) if str(n) not in names]
    assert not missing, f"docs/theory.md lacks the labels (eq. N) for {missing}"


def test_every_theory_citation_resolves_to_a_label():
    labels = {name for name, _ in _theory_labels()}
    citations = _citations()
    assert citations, "no 'docs/theory.md eq. N' citation found: the pattern or the file list is wrong"
    unresolved = [f"{where}: {text!r} -> eq. {label}" for label, where, text in citations if label not in labels]
    assert not unresolved, "citations of docs/theory.md with no such label:\n" + "\n".join(unresolved)


def test_citation_pattern_reads_ranges_and_lists():
    def labels(text):
        return [label for m in _CITATION.finditer(text) for label in _cited(m)]

    assert labels("docs/theory.md eq. 4, the table") == ["4"]
    assert labels("(docs/theory.md, eq. 11a)") == ["11a"]
    assert labels("docs/theory.md eqs. 29-32") == ["29", "30", "31", "32"]
    assert labels("docs/theory.md eqs. 4–5 and 8") == ["4", "5", "8"]
    assert labels("docs/theory.md\n    # eq. 10") == ["10"]


# The design document the maps started from is not shipped; the code cites docs/theory.md instead, and no
# file refers to that document, or to the task that asked for the project, by a nickname.
_NICKNAMES = re.compile(r"\bthe\s+seed\b|\bseed['’]s\b|\bseed\s+eqs?\b|\bthe\s+core\s+issue\b", re.IGNORECASE)
_SHIPPED = ["torchlie", "csrc", "tests", "examples", "benchmarks"]


def test_no_file_cites_the_design_document_by_nickname():
    hits = []
    for folder in _SHIPPED:
        for path in sorted((ROOT / folder).rglob("*")):
            if not path.is_file() or "__pycache__" in path.parts:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:  # figures, built libraries
                continue
            for i, line in enumerate(text.splitlines(), 1):
                if _NICKNAMES.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "cite docs/theory.md (or say what is meant) instead of:\n" + "\n".join(hits)
