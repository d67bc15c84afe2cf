"""Which rps generation a script is written for, from the names it uses.

:func:`detect_generation` reads the script (nothing is run) and collects the uses of
names that only one generation has (``rps_names.json``, :mod:`robotarium_shim.rps.rps_names`):

* modules it imports (``rps.utilities.sensors`` is 2.x's, ``barrier_certificates2``
  classic's) and names it imports from rps modules (``from rps.utilities.misc import
  create_at_position``), or reads from them (``misc.at_pose``), or uses bare after a star
  import (``at_pose`` after ``from rps.utilities.misc import *``, ``plt`` after classic's);
* attributes it reads on its ``Robotarium`` objects (names bound to a ``Robotarium(...)``
  call, ``self.r`` included) or on the class, directly or as ``getattr(r, "name")``;
* the end-of-run calls on any object: ``.debug()`` (no arguments) is 2.x's,
  ``.call_at_scripts_end()`` classic's;
* ``Robotarium(...)`` given a 2.x-only keyword (2.x), or positional arguments (classic:
  rps 2.x's constructor takes keywords only).

A use guarded by the script itself is no evidence: a name tested with ``hasattr`` (on the
same object), read with ``getattr(obj, name, default)``, or used inside a ``try`` that
catches ``AttributeError``/``ImportError`` (or any exception).  Uses of one generation
only decide it; uses of both are ambiguous (the caller refuses and asks for
``--generation``); no use at all gives classic, the PyPI package.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field

from robotarium_shim.rps.generations import GEN2_KEYWORDS
from robotarium_shim.rps.rps_names import modules_of, robotarium_names

GUARD_EXCEPTIONS = frozenset(
    ("AttributeError", "ImportError", "ModuleNotFoundError", "Exception", "BaseException")
)


@dataclass(frozen=True)
class Detection:
    """The generation a script is written for (None: it uses names of both) and why."""

    generation: str | None
    classic: tuple[str, ...] = ()
    gen2: tuple[str, ...] = ()

    @property
    def reason(self) -> str:
        """One sentence: what the decision rests on."""
        if self.generation is None:
            return (
                f"it uses names only classic rps has ({_listed(self.classic)}) and names only "
                f"rps 2.x has ({_listed(self.gen2)})"
            )
        if self.generation == "2.x":
            return f"it uses {_listed(self.gen2)}, which only rps 2.x has"
        if self.classic:
            return f"it uses {_listed(self.classic)}, which only classic rps has"
        return "it uses no name that only one generation has; classic (the PyPI rps) by default"


def _listed(uses: tuple[str, ...], most: int = 4) -> str:
    shown = ", ".join(uses[:most])
    return shown + (f" and {len(uses) - most} more" if len(uses) > most else "")


@dataclass
class _Tables:
    modules: dict[str, dict[str, set[str]]] = field(default_factory=dict)  # module -> gen -> names
    star: dict[str, dict[str, set[str]]] = field(default_factory=dict)
    robotarium: dict[str, frozenset[str]] = field(default_factory=dict)


def _tables() -> _Tables:
    t = _Tables()
    for gen in ("classic", "2.x"):
        for module, names in modules_of(gen).items():
            t.modules.setdefault(module, {})[gen] = set(names["names"])
            t.star.setdefault(module, {})[gen] = set(names["star"])
        t.robotarium[gen] = robotarium_names(gen)
    return t


def _only(sets: dict[str, set[str]] | dict[str, frozenset[str]], name: str) -> str | None:
    """The one generation whose set has ``name`` (None: both or neither)."""
    having = [gen for gen in ("classic", "2.x") if name in sets.get(gen, ())]
    return having[0] if len(having) == 1 else None


class _Reader(ast.NodeVisitor):
    def __init__(self, tables: _Tables) -> None:
        self.t = tables
        self.uses: dict[str, list[str]] = {"classic": [], "2.x": []}
        self.aliases: dict[str, str] = {}  # local name -> rps module
        self.classes: set[str] = set()  # local expressions naming the Robotarium class
        self.objects: set[str] = set()  # local expressions holding a Robotarium object
        self.stars: list[str] = []
        self.bound: set[str] = set()
        self.tested: set[tuple[str, str]] = set()
        self.guard = 0

    # -------------------------------------------------------------- evidence

    def use(self, gen: str | None, what: str, node: ast.AST) -> None:
        if gen is not None and not self.guard:
            self.uses[gen].append(f"{what} (line {getattr(node, 'lineno', '?')})")

    def module(self, name: str, node: ast.AST) -> None:
        having = [
            g for g in ("classic", "2.x") if name in self.t.modules and g in self.t.modules[name]
        ]
        if name.startswith("rps.") and len(having) == 1:
            self.use(having[0], f"module {name}", node)

    # -------------------------------------------------------------- imports

    def visit_Import(self, node: ast.Import) -> None:
        for a in node.names:
            self.module(a.name, node)
            if a.asname and a.name.startswith("rps"):
                self.aliases[a.asname] = a.name
            elif a.name.split(".")[0] == "rps":
                self.aliases["rps"] = "rps"
            self.bound.add((a.asname or a.name).split(".")[0])

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        module = node.module or ""
        if node.level or not (module == "rps" or module.startswith("rps.")):
            for a in node.names:
                self.bound.add(a.asname or a.name)
            return
        self.module(module, node)
        for a in node.names:
            if a.name == "*":
                self.stars.append(module)
                continue
            full = f"{module}.{a.name}"
            local = a.asname or a.name
            self.bound.add(local)
            if full in self.t.modules:
                self.module(full, node)
                self.aliases[local] = full
                continue
            self.use(_only(self.t.modules.get(module, {}), a.name), f"{full}", node)
            if a.name == "Robotarium" or a.name in ("RobotariumABC", "ARobotarium"):
                self.classes.add(local)

    # -------------------------------------------------------------- names

    def _dotted(self, node: ast.AST) -> str | None:
        if isinstance(node, ast.Name):
            return self.aliases.get(node.id)
        if isinstance(node, ast.Attribute):
            base = self._dotted(node.value)
            return None if base is None else f"{base}.{node.attr}"
        return None

    def _is_class(self, node: ast.AST) -> bool:
        if isinstance(node, ast.Name) and node.id in self.classes:
            return True
        dotted = self._dotted(node)
        return dotted is not None and dotted.rsplit(".", 1)[-1] in (
            "Robotarium",
            "ARobotarium",
            "RobotariumABC",
        )

    def attribute(self, obj: ast.AST, name: str, node: ast.AST) -> None:
        key = ast.unparse(obj)
        if (key, name) in self.tested:
            return
        module = self._dotted(obj)
        if module is not None and module in self.t.modules:
            if f"{module}.{name}" in self.t.modules:
                self.module(f"{module}.{name}", node)
            else:
                self.use(_only(self.t.modules[module], name), f"{module}.{name}", node)
        elif key in self.objects or self._is_class(obj):
            self.use(_only(self.t.robotarium, name), f"{key}.{name}", node)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if isinstance(node.ctx, ast.Load):
            self.attribute(node.value, node.attr, node)
        self.generic_visit(node)

    def visit_Name(self, node: ast.Name) -> None:
        if isinstance(node.ctx, ast.Load) and node.id not in self.bound:
            for module in self.stars:
                self.use(
                    _only(self.t.star.get(module, {}), node.id),
                    f"{node.id} (from {module} import *)",
                    node,
                )

    # -------------------------------------------------------------- calls

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        if isinstance(func, ast.Name) and func.id in ("hasattr", "getattr") and len(node.args) >= 2:
            target, attr = node.args[0], node.args[1]
            if isinstance(attr, ast.Constant) and isinstance(attr.value, str):
                if func.id == "getattr" and len(node.args) == 2:
                    self.attribute(target, attr.value, node)
        if (
            isinstance(func, ast.Attribute)
            and not node.args
            and not node.keywords
            and ast.unparse(func.value) not in self.objects  # those count as attributes
            and (ast.unparse(func.value), func.attr) not in self.tested
        ):
            if func.attr == "debug":
                self.use("2.x", "debug()", node)
            elif func.attr == "call_at_scripts_end":
                self.use("classic", "call_at_scripts_end()", node)
        if self._is_class(func):
            for k in node.keywords:
                if k.arg in GEN2_KEYWORDS:
                    self.use("2.x", f"Robotarium({k.arg}=...)", node)
            if node.args:
                self.use("classic", "Robotarium(...) with positional arguments", node)
        self.generic_visit(node)

    # -------------------------------------------------------------- bindings

    def visit_Assign(self, node: ast.Assign) -> None:
        if isinstance(node.value, ast.Call) and self._is_class(node.value.func):
            for target in node.targets:
                self.objects.add(ast.unparse(target))
        elif self._is_class(node.value):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    self.classes.add(target.id)
        self.generic_visit(node)

    def visit_If(self, node: ast.If) -> None:
        # both branches of `if hasattr(r, "debug"): ... else: ...` are written for either rps
        guarded = any(_is_probe(n) for n in ast.walk(node.test))
        self.visit(node.test)
        self.guard += guarded
        for child in [*node.body, *node.orelse]:
            self.visit(child)
        self.guard -= guarded

    def visit_Try(self, node: ast.Try) -> None:
        guarded = any(_catches(h.type) for h in node.handlers)
        self.guard += guarded
        for child in node.body:
            self.visit(child)
        self.guard -= guarded
        for child in [*node.handlers, *node.orelse, *node.finalbody]:
            self.visit(child)


def _is_probe(node: ast.AST) -> bool:
    """``hasattr(x, "name")`` or ``getattr(x, "name", default)``: a test for a name."""
    return (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id in ("hasattr", "getattr")
        and len(node.args) >= 2
        and isinstance(node.args[1], ast.Constant)
        and isinstance(node.args[1].value, str)
        and (node.func.id == "hasattr" or len(node.args) == 3)
    )


def _catches(kind: ast.AST | None) -> bool:
    if kind is None:
        return True
    if isinstance(kind, ast.Tuple):
        return any(_catches(k) for k in kind.elts)
    return isinstance(kind, ast.Name) and kind.id in GUARD_EXCEPTIONS


def _prepare(reader: _Reader, tree: ast.AST) -> None:
    """First pass: what the script binds itself, and the hasattr/getattr-with-default tests."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store | ast.Del):
            reader.bound.add(node.id)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            reader.bound.add(node.name)
        elif isinstance(node, ast.arg):
            reader.bound.add(node.arg)
        elif _is_probe(node):
            assert isinstance(node, ast.Call) and isinstance(node.args[1], ast.Constant)
            reader.tested.add((ast.unparse(node.args[0]), node.args[1].value))


def detect_generation(source: str, filename: str = "<script>") -> Detection:
    """The generation the Robotarium script ``source`` is written for (see the module).

    Raises:
        SyntaxError: ``source`` is not Python.
    """
    tree = ast.parse(source, filename=filename)
    reader = _Reader(_tables())
    _prepare(reader, tree)
    reader.visit(tree)
    classic, gen2 = tuple(reader.uses["classic"]), tuple(reader.uses["2.x"])
    if classic and gen2:
        return Detection(None, classic, gen2)
    return Detection("2.x" if gen2 else "classic", classic, gen2)
