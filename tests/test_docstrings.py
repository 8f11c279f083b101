"""Every public function and class of the package carries a numpydoc docstring: a ``Parameters``
section naming each of its parameters, and a ``Returns`` (or ``Yields``) section when it returns
a value.  Read from the source (ast), so that nothing is imported and generated code is left out.

Public: a module-level function or class whose name has no leading underscore, in a module whose
name has none (``plugin.py``, written by SWIG from the C++ headers, is generated and left out), and
each such class's methods without a leading underscore (properties are attributes: a docstring
saying what and in which unit is enough).
A class's parameters are its ``__init__``'s, or a dataclass's fields (which may be listed under
``Attributes`` instead); an exception or warning class that takes only its message needs no section.  A function that returns nothing (no
``return value`` or ``yield`` in its body) needs no ``Returns``.
"""
import ast
import pathlib
import re

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "python" / "openmmdem"
GENERATED = {"plugin.py"}
_SECTION = re.compile(r"^(?P<indent>[ \t]*)(?P<name>[A-Z][A-Za-z ]+)\n[ \t]*-{3,}[ \t]*$", re.M)


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.name in GENERATED or rel.name == "__main__.py":
            continue
        if any(part.startswith("_") and part != "__init__.py" for part in rel.parts):
            continue
        yield rel, ast.parse(path.read_text())


def sections(doc):
    """{section name: its text} of a numpydoc docstring."""
    found = list(_SECTION.finditer(doc))
    out = {}
    for k, m in enumerate(found):
        end = found[k + 1].start() if k + 1 < len(found) else len(doc)
        out[m.group("name").strip()] = doc[m.end():end]
    return out


def documented_names(text):
    """Parameter names of a Parameters section: ``name : type`` or ``a, b : type`` lines at the
    section's own indentation (descriptions are indented further)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        return set()
    base = min(len(ln) - len(ln.lstrip()) for ln in lines)
    names = set()
    for ln in lines:
        if len(ln) - len(ln.lstrip()) == base:
            head = ln.split(":", 1)[0]
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _parameters(fn, skip_first):
    a = fn.args
    skip_first = skip_first or getattr(fn, "_bound", False)
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return names[1:] if skip_first and names else names


def _returns_value(fn):
    def walk(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            if isinstance(child, (ast.Yield, ast.YieldFrom)):
                return True
            if isinstance(child, ast.Return) and child.value is not None and not (
                    isinstance(child.value, ast.Constant) and child.value.value is None):
                return True
            if walk(child):
                return True
        return False
    return walk(fn)


def _is_dataclass(cls):
    return any((isinstance(d, ast.Name) and d.id == "dataclass")
               or (isinstance(d, ast.Call) and getattr(d.func, "id", None) == "dataclass")
               for d in cls.decorator_list)


def _class_parameters(cls):
    init = next((n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
    if init is not None:
        return _parameters(init, skip_first=True)
    if _is_dataclass(cls):
        return [n.target.id for n in cls.body if isinstance(n, ast.AnnAssign)
                and isinstance(n.target, ast.Name) and "ClassVar" not in ast.unparse(n.annotation)]
    return []


def problems(node, qualname):
    """What the docstring of ``node`` (a function or class) lacks, as short strings."""
    doc = ast.get_docstring(node)
    if not doc:
        return [f"{qualname}: no docstring"]
    found = sections(doc)
    out = []
    if isinstance(node, ast.ClassDef):
        params = _class_parameters(node)
    else:
        params = _parameters(node, skip_first=False)
        if _returns_value(node) and not ({"Returns", "Yields"} & set(found)):
            out.append(f"{qualname}: no Returns section")
    # a dataclass's fields may be listed as its Attributes (they are both)
    key = "Attributes" if (isinstance(node, ast.ClassDef) and _is_dataclass(node)
                           and "Parameters" not in found and "Attributes" in found) else "Parameters"
    if params:
        if key not in found:
            out.append(f"{qualname}: no Parameters section (for {', '.join(params)})")
        else:
            missing = [p for p in params if p not in documented_names(found[key])]
            if missing:
                out.append(f"{qualname}: Parameters does not name {', '.join(missing)}")
    return out


def _decorators(fn):
    return {getattr(d, "id", None) or getattr(d, "attr", None) for d in fn.decorator_list}


def public_objects():
    for rel, tree in _modules():
        module = rel.with_suffix("").as_posix().replace("/", ".")
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                yield f"{module}.{node.name}", node
                if isinstance(node, ast.ClassDef):
                    for m in node.body:
                        if not isinstance(m, ast.FunctionDef) or m.name.startswith("_"):
                            continue
                        if "setter" in _decorators(m):      # documented by its property
                            continue
                        if {"property", "cached_property"} & _decorators(m):
                            if not ast.get_docstring(m):
                                yield f"{module}.{node.name}.{m.name}", m   # reported: no docstring
                            continue
                        m._bound = "staticmethod" not in _decorators(m)   # self or cls comes first
                        yield f"{module}.{node.name}.{m.name}", m


def test_every_public_function_and_class_has_numpydoc_sections():
    found = list(public_objects())
    assert len(found) > 250          # the walk sees the package, methods included
    bad = [p for name, node in found for p in problems(node, name)]
    assert not bad, f"{len(bad)} docstrings lack numpydoc sections:\n" + "\n".join(bad)


@pytest.mark.parametrize("source, complaint", [
    ('def f(x):\n    """Does f."""\n    return x\n', "no Parameters section"),
    ('def f(x):\n    """Does f.\n\n    Parameters\n    ----------\n    x : float\n        m.\n    """\n'
     '    return x\n', "no Returns section"),
    ('def f(x, y):\n    """Does f.\n\n    Parameters\n    ----------\n    x : float\n        m.\n    """\n',
     "does not name y"),
    ('class C:\n    """A C."""\n    def __init__(self, a):\n        pass\n', "no Parameters section"),
    ('def f():\n    pass\n', "no docstring"),
])
def test_the_check_finds_what_is_missing(source, complaint):
    node = ast.parse(source).body[0]
    assert any(complaint in p for p in problems(node, "m.f"))


def test_the_check_accepts_a_complete_docstring():
    source = ('def f(a, b=1, *rest, **kw):\n    """Does f.\n\n    Parameters\n    ----------\n'
              '    a, b : float\n        Lengths (m).\n    *rest : float\n        More (m).\n'
              '    **kw\n        Options.\n\n    Returns\n    -------\n    float\n        Sum (m).\n'
              '    """\n    return a + b\n')
    assert problems(ast.parse(source).body[0], "m.f") == []
