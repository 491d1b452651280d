"""Sphinx glue for mrctrl's docstrings and API reference.

* **House docstring style.** mrctrl's docstrings open their parameter and attribute lists with a bare
  ``Parameters`` / ``Attributes`` line followed by indented ``name: description`` entries. Napoleon's Google
  style reads exactly that once the header ends with a colon, which :func:`house_style` adds (only when the
  block below really is a ``name: ...`` list; prose under such a header is left alone).
* **Public import paths.** The reference documents every object where a user imports it (``mrctrl.Airframe``,
  ``controllers.QPAllocator``), while type hints and docstrings name where it is defined
  (``mrctrl.airframe.Airframe``). :func:`public_path` resolves such a reference to the documented entry, so
  moving a class between modules does not break the reference.
* **A page per module.** :func:`write_module_pages` walks the three packages (the command-line package aside)
  and writes ``docs/api/modules/`` at every build: one page per module with what autodoc finds there, minus
  the objects documented under a public path elsewhere (those are linked). A module that moves needs no edit here.
* **Gallery figures without pyplot.** ``analysis``' plot functions build plain ``matplotlib.figure.Figure``
  objects (no pyplot, no global state), which sphinx-gallery's matplotlib scraper does not see;
  :func:`figure_scraper` saves those an example holds.
* **Completeness.** :func:`check_public_api` fails the build (a warning, an error under ``-W``) when a name in
  the ``__all__`` of ``mrctrl``, ``controllers`` or ``analysis`` has no entry in the reference.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import pkgutil
import re
from pathlib import Path
from typing import Any

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.environment import BuildEnvironment
from sphinx.util import logging

logger = logging.getLogger(__name__)

PACKAGES = ("mrctrl", "controllers", "analysis")
"""The packages whose ``__all__`` the reference must cover, name by name."""

SKIPPED_MODULES = ("mrctrl.cli", "mrctrl.__main__")
"""Not in the module index: the command line is argparse and printing (docs/guide/cli.md documents it)."""

_HEADER = re.compile(r"^(\s*)(Parameters|Attributes)(\s*\(.*\))?\s*$")
_NAMES = r"[A-Za-z_]\w*(?:\s*,\s*[A-Za-z_]\w*)*"
_ENTRY = re.compile(rf"^(\s+)({_NAMES})\s*:\s+(.*)$")
_LITERAL = re.compile(r"(``.+?``|`[^`]+`_?|:\w+:`[^`]+`)")
_BARS = re.compile(r"(?<![\\|\w])\|(?=[^\s|])([^|\n]*?[^\s|\\])\|(?![A-Za-z0-9|])")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def house_style(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """mrctrl's plain-text docstrings, made reStructuredText that Napoleon reads.

    * ``Parameters`` / ``Attributes`` blocks of ``name: text`` entries become Google-style sections, one name
      per entry: ``a, b: text`` is split, and so are ``a: text; b: text`` and ``a: text.  b: text`` when ``b``
      is a parameter or attribute of the object. A parenthetical after the header stays as a sentence. Prose
      under such a header is left as it is.
    * ``|x|`` (an absolute value or a norm, not a substitution) is escaped outside literals."""
    lines[:] = _escape_bars_outside_literal_blocks(lines)
    known = _known_names(obj)
    i = 0
    while i < len(lines):
        m = _HEADER.match(lines[i])
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if m and (_ENTRY.match(nxt) or _NAME_LIST.match(nxt)) and _indent(nxt) > len(m.group(1)):
            end, block = _section(lines, i + 1, _indent(nxt), known)
            header = [f"{m.group(1)}{m.group(2)}:"]
            if m.group(3):
                header = [f"{m.group(1)}{m.group(3).strip()[1:-1].capitalize()}:", "", *header]
            lines[i:end] = [*header, *block]
            i += len(header) + len(block)
        else:
            i += 1


_NAME_LIST = re.compile(rf"^(\s+)({_NAMES}),\s*$")
_SPLIT = re.compile(rf"(;\s+|\.\s+|\s{{2,}})({_NAMES}):\s+")


def _known_names(obj: Any) -> set[str]:
    """The parameters and attributes an entry may name (its signature's, its annotations', its members')."""
    names: set[str] = set()
    try:
        names |= set(inspect.signature(obj).parameters)
    except (TypeError, ValueError):
        pass
    if inspect.isclass(obj):
        for klass in obj.__mro__:
            names |= set(getattr(klass, "__annotations__", {}))
        names |= {n for n in dir(obj) if not n.startswith("_")}
    return names


def _escape_bars_outside_literal_blocks(lines: list[str]) -> list[str]:
    out, literal_indent = [], None
    for line in lines:
        if literal_indent is not None and line.strip() and _indent(line) <= literal_indent:
            literal_indent = None
        out.append(line if literal_indent is not None else _escape_bars(line))
        if literal_indent is None and line.rstrip().endswith("::"):
            literal_indent = _indent(line)
    return out


def _escape_bars(line: str) -> str:
    parts = _LITERAL.split(line)
    return "".join(part if k % 2 else _BARS.sub(r"\\|\1\\|", part) for k, part in enumerate(parts))


def _section(lines: list[str], start: int, base: int, known: set[str]) -> tuple[int, list[str]]:
    """The entries from ``start`` (indent ``base``) to the end of the block, one name each, and the end."""
    entries: list[tuple[str, list[str]]] = []
    pending = ""
    i = start
    while i < len(lines) and (not lines[i].strip() or _indent(lines[i]) >= base):
        line = lines[i]
        at_base = _indent(line) == base
        m = _ENTRY.match(line) if at_base else None
        names = _NAME_LIST.match(line) if at_base else None
        if names:
            pending += names.group(2) + ", "
        elif m:
            entries.append((pending + m.group(2), [m.group(3)]))
            pending = ""
        elif line.strip() and entries:
            entries[-1][1].append(line.strip())  # a continuation, however it is indented
        elif not line.strip() and entries and i + 1 < len(lines) and lines[i + 1].strip() \
                and _indent(lines[i + 1]) >= base:
            entries[-1][1].append("")
        else:
            break
        i += 1
    pad = " " * base
    out: list[str] = []
    for names, text in entries:
        for sub_names, sub_text in _split_inline(names, "\n".join(text), known):
            first, *others = re.split(r"\s*,\s*", sub_names)
            body = sub_text.split("\n")
            out.append(f"{pad}{first}: {body[0]}")
            out += [f"{pad}    {t}" if t else "" for t in body[1:]]
            repeat = len(body) == 1 and len(body[0]) < 60  # a short text is repeated, a long one referred to
            out += [f"{pad}{other}: {body[0] if repeat else f'as ``{first}``.'}" for other in others]
    return i, out


def _split_inline(names: str, text: str, known: set[str]) -> list[tuple[str, str]]:
    """``a: text; b: text`` -> two entries, when every name after a separator is one the object has."""
    result, cut, current = [], 0, names
    for m in _SPLIT.finditer(text):
        following = re.split(r"\s*,\s*", m.group(2))
        if known and all(n in known for n in following):
            result.append((current, text[cut:m.start()] + m.group(1).strip()))
            current, cut = m.group(2), m.end()
    result.append((current, text[cut:]))
    return [(n, t.strip().rstrip(";").rstrip()) for n, t in result]


def _import(path: str) -> Any:
    """The object at a dotted path, or None. An attribute wins over a submodule of the same name, as in
    ``from analysis import sweep`` (the function, not the module ``analysis.sweep``)."""
    parts = path.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
            return obj
        except AttributeError:
            break
    try:
        return importlib.import_module(path)
    except ImportError:
        return None


def _canonical(obj: Any) -> str | None:
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str) and "<" not in qualname:
        return f"{module}.{qualname}"
    return None


def _alias_map(env: BuildEnvironment) -> dict[str, str]:
    """Where each documented class or function is defined -> the public path it is documented under."""
    cached = getattr(env, "_mrctrl_aliases", None)
    if cached is not None:
        return cached
    aliases: dict[str, str] = {}
    objects = env.get_domain("py").objects
    for fullname, entry in sorted(objects.items(), key=lambda item: len(item[0])):
        if entry.objtype not in ("class", "exception", "function", "data"):
            continue
        parent, _, last = fullname.rpartition(".")
        holder = _import(parent) if parent else None
        obj = getattr(holder, last, None) if holder is not None else None  # analysis.sweep: the function
        obj = obj if obj is not None else _import(fullname)
        canonical = _canonical(obj) if obj is not None else None
        if canonical and canonical != fullname and canonical not in objects:
            aliases.setdefault(canonical, fullname)  # the shortest documented name wins
    env._mrctrl_aliases = aliases  # type: ignore[attr-defined]
    return aliases


def _documented(target: str, objects: dict[str, Any], aliases: dict[str, str]) -> str | None:
    """The documented name of a dotted path: itself, or with its longest aliased prefix replaced."""
    if target in objects:
        return target
    parts = target.split(".")
    for cut in range(len(parts), 0, -1):
        prefix = ".".join(parts[:cut])
        if prefix in aliases:
            candidate = ".".join([aliases[prefix], *parts[cut:]])
            return candidate if candidate in objects else None
    return None


def public_path(app: Sphinx, env: BuildEnvironment, node: Any, contnode: Any) -> Any:
    """Resolve a Python reference that names an object by another valid path.

    ``mrctrl.airframe.Airframe`` (where it is defined), ``controllers.mpc.NMPC`` (a sub-package's export) and a
    bare ``MPCStatus`` in a module that imports it all lead to the entry the object is documented under."""
    if node.get("refdomain") != "py":
        return None
    objects = env.get_domain("py").objects
    aliases = _alias_map(env)
    target = node.get("reftarget", "").lstrip(".~")
    candidates = [target]
    for context in (node.get("py:class"), node.get("py:module")):
        if context:
            candidates.append(f"{context}.{target}")
    if node.get("py:module") and node.get("py:class"):
        candidates.append(f"{node['py:module']}.{node['py:class']}.{target}")
    for candidate in candidates:
        found = _resolve_path(candidate, objects, aliases) or _owner(candidate, objects, aliases)
        if found is not None:
            return _xref(app, env, node, found, contnode)
    # a name that the surrounding module does not import (a summary line, a module docstring): the one
    # documented object of that name, then its member
    head, _, rest = target.partition(".")
    matches = [name for name in objects if name.endswith(f".{head}")]
    if matches and len({id(_import(name)) for name in matches}) == 1:
        owner = min(matches, key=len)
        found = _resolve_path(f"{owner}.{rest}", objects, aliases) or _owner(f"{owner}.{rest}", objects, aliases) \
            if rest else owner
        if found is not None:
            return _xref(app, env, node, found, contnode)
    if node["reftype"] == "mod" and (Path(app.srcdir) / "api" / "modules" / f"{target}.rst").is_file():
        # a module that shares its name with the function it exports: its page, not an index entry
        ref = nodes.reference("", "", internal=True,
                              refuri=app.builder.get_relative_uri(node["refdoc"], f"api/modules/{target}"))
        ref += contnode
        return ref
    return None


def _xref(app: Sphinx, env: BuildEnvironment, node: Any, target: str, contnode: Any) -> Any:
    """A reference to a documented object by any role (``:class:`` naming a method still links)."""
    return env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder, "obj", target, node, contnode)


def _resolve_path(path: str, objects: dict[str, Any], aliases: dict[str, str]) -> str | None:
    """The documented name of what ``path`` names, directly, by an aliased prefix or by importing it."""
    found = _documented(path, objects, aliases)
    if found is None and "." in path:
        obj = _import(path)
        canonical = obj.__name__ if inspect.ismodule(obj) else _canonical(obj) \
            if obj is not None and (inspect.isclass(obj) or inspect.isroutine(obj)) else None
        found = _documented(canonical, objects, aliases) if canonical else None
    return found


def _owner(path: str, objects: dict[str, Any], aliases: dict[str, str]) -> str | None:
    """For a member without an entry of its own (a dataclass field, described in its class's "Variables"; a
    constant without a doc comment): the documented class or module that holds it."""
    if "." not in path:
        return None
    parent, name = path.rsplit(".", 1)
    owner = _resolve_path(parent, objects, aliases)
    holder = _import(parent)
    if owner is None and inspect.isclass(holder):  # an undocumented class: its module's page
        owner = _resolve_path(holder.__module__, objects, aliases)
    if owner is None or objects[owner].objtype not in ("class", "exception", "module"):
        return None
    if holder is None or not (hasattr(holder, name) or inspect.isclass(holder)):  # an instance attribute
        return None
    if objects[owner].objtype == "module" and not (inspect.isclass(getattr(holder, name)) or
                                                   inspect.isroutine(getattr(holder, name))):
        return _defining_module_of_data(owner, name, objects)
    return owner


def _defining_module_of_data(module: str, name: str, objects: dict[str, Any]) -> str:
    """The documented module whose source assigns the constant ``name`` (``module`` may only import it)."""
    value = getattr(importlib.import_module(module), name)
    for other, entry in objects.items():
        if entry.objtype != "module" or other == module:
            continue
        mod = importlib.import_module(other)
        if getattr(mod, name, None) is value and re.search(rf"^{re.escape(name)}\s*[:=]",
                                                          inspect.getsource(mod), flags=re.M):
            return other
    return module


def _defining_module(node: Any) -> Any:
    """The module that defines the object whose documentation holds this reference, or None: the innermost
    described class or function around the node, else the module of the page (``py:module``)."""
    from sphinx import addnodes

    parent = node.parent
    while parent is not None:
        if isinstance(parent, addnodes.desc):
            for sig in parent.findall(addnodes.desc_signature):
                obj = _import(f"{sig.get('module')}.{sig.get('fullname')}") if sig.get("module") else None
                obj = inspect.unwrap(obj) if callable(obj) else obj
                module = getattr(obj, "__module__", None) if (inspect.isclass(obj) or inspect.isroutine(obj)) \
                    else None
                if isinstance(module, str):
                    return importlib.import_module(module)
                break
        parent = parent.parent
    context = node.get("py:module")
    obj = _import(context) if context else None
    return obj if inspect.ismodule(obj) else None


def qualify_short_references(app: Sphinx, doctree: Any) -> None:
    """A bare name (``Allocator``, ``MPCStatus``, ``Capability.pseudo_inverse``) means what it means in the
    module that defines the documented object: ``LQRController``'s ``Allocator`` is
    :class:`controllers.common.Allocator`, not the allocation package's. Rewritten to that object's canonical
    path (a constant: the module's), which :func:`public_path` then maps."""
    from sphinx.addnodes import pending_xref

    for node in doctree.findall(pending_xref):
        target = node.get("reftarget", "").lstrip("~")
        if node.get("refdomain") != "py" or not target:
            continue
        module = _defining_module(node)
        if (target.startswith(".") or node.get("refspecific")) and module is not None:
            # ``.qp.QPAllocator``: relative to the module's package, as in Python
            package = module.__name__ if hasattr(module, "__path__") else module.__name__.rpartition(".")[0]
            relative = f"{package}.{target.lstrip('.')}"
            if _import(relative) is not None:
                node["reftarget"], node["refspecific"] = relative, False
                continue
            if target.startswith("."):
                continue
        head, _, rest = target.partition(".")
        if module is None or head in PACKAGES:  # already a full path
            continue
        obj = getattr(module, head, None)
        if obj is None:
            continue
        if inspect.ismodule(obj):
            canonical = obj.__name__
        elif inspect.isclass(obj) or inspect.isroutine(obj):
            canonical = _canonical(obj)
        else:
            canonical = f"{module.__name__}.{head}"
        if canonical:
            node["reftarget"] = ".".join(part for part in (canonical, rest) if part)
            node["refspecific"] = False


def public_bases(app: Sphinx, name: str, obj: Any, options: Any, bases: list[type]) -> None:
    """``Bases:`` shows no private class (``_WindBase``): each is replaced by its own public bases."""
    i = 0
    while i < len(bases):
        if bases[i].__name__.startswith("_"):
            bases[i:i + 1] = [b for b in bases[i].__bases__ if b is not object] or []
        else:
            i += 1


@functools.lru_cache(maxsize=1)
def all_modules() -> tuple[str, ...]:
    """Every importable module of the three packages, sorted, the skipped ones aside."""
    names = []
    for package in PACKAGES:
        pkg = importlib.import_module(package)
        names.append(package)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}."):
            if not info.name.startswith(SKIPPED_MODULES) and not info.name.rsplit(".", 1)[-1].startswith("_"):
                names.append(info.name)
    return tuple(sorted(names))


def public_names(modules: tuple[str, ...]) -> dict[str, str]:
    """Where each object of an ``__all__`` is defined -> the shortest ``module.name`` exporting it.

    A re-export from another top-level package (``analysis.WrenchSet``) loses to one in the object's own
    package (``mrctrl.capability.WrenchSet``)."""
    found: dict[str, list[str]] = {}
    for name in modules:
        module = importlib.import_module(name)
        for item in getattr(module, "__all__", ()):
            obj = getattr(module, item, None)
            canonical = _canonical(obj) if (inspect.isclass(obj) or inspect.isroutine(obj)) else None
            found.setdefault(canonical or f"{name}.{item}", []).append(f"{name}.{item}")
    best = {}
    for canonical, paths in found.items():
        root = canonical.split(".")[0]
        best[canonical] = min(paths, key=lambda p: (p.split(".")[0] != root, p.count("."), len(p)))
    return best


def _module_page(name: str, public: dict[str, str]) -> str:
    module = importlib.import_module(name)
    listed = getattr(module, "__all__", None)
    exclude, elsewhere = [], []
    candidates = listed if listed is not None else [k for k, v in vars(module).items() if not k.startswith("_")
                                                     and getattr(v, "__module__", None) == name]
    for item in candidates:
        obj = getattr(module, item, None)
        canonical = _canonical(obj) if (inspect.isclass(obj) or inspect.isroutine(obj)) else f"{name}.{item}"
        home = public.get(canonical or "", None)
        if home is None and listed is not None and canonical and not canonical.startswith(f"{name}."):
            home = canonical  # listed here, documented where it is defined
        on_a_public_page = name in PACKAGES  # the pages of docs/api/*.rst document these three __all__s
        if home is not None and (home != f"{name}.{item}" or on_a_public_page):
            exclude.append(item)
            role = "class" if inspect.isclass(obj) else "func" if inspect.isroutine(obj) else "data"
            elsewhere.append(f":{role}:`{home}`")
    lines = [f"``{name}``", "=" * (len(name) + 4), "", "Units, frames and signs: :doc:`/conventions`.", ""]
    if name in public.values():
        # the module shares its name with a function it exports (analysis.sweep.sweep is analysis.sweep):
        # its page indexes the members one by one, not the module
        lines += [f".. automodule:: {name}", "   :no-index:", "", f".. currentmodule:: {name}", ""]
        for item in _documented_members(module, listed):
            if item not in exclude:
                kind = "class" if inspect.isclass(getattr(module, item)) else "function" \
                    if inspect.isroutine(getattr(module, item)) else "data"
                lines += [f".. auto{kind}:: {item}", *(["   :members:", "   :show-inheritance:"]
                                                     if kind == "class" else []), ""]
    else:
        lines += [f".. automodule:: {name}", "   :members:", "   :show-inheritance:"]
        if exclude:
            lines.append(f"   :exclude-members: {', '.join(sorted(exclude))}")
    if elsewhere:
        lines += ["", f"Also here, documented under its public path: {', '.join(elsewhere)}."]
    children = [m for m in all_modules() if "." in m and m.rsplit(".", 1)[0] == name]
    if children:
        lines += ["", ".. rubric:: Modules", "", ".. toctree::", "   :maxdepth: 1", "",
                  *[f"   {m}" for m in children]]
    return "\n".join(lines) + "\n"


def _documented_members(module: Any, listed: Any) -> list[str]:
    """What ``automodule :members:`` documents: the ``__all__``, else the public classes and functions defined
    in the module with a docstring and the constants with a doc comment, in source order."""
    from sphinx.pycode import ModuleAnalyzer

    if listed is not None:
        return list(listed)
    analyzer = ModuleAnalyzer.for_module(module.__name__)
    attr_docs = {name for (scope, name) in analyzer.find_attr_docs() if scope == ""}
    order = analyzer.tagorder
    names = [k for k, v in vars(module).items() if not k.startswith("_") and (
        ((inspect.isclass(v) or inspect.isroutine(v)) and v.__module__ == module.__name__ and v.__doc__)
        or k in attr_docs)]
    return sorted(names, key=lambda k: order.get(k, 10**6))


def write_module_pages(app: Sphinx) -> None:
    """Write docs/api/modules/: an index and one page per module (rewritten only when they change)."""
    folder = Path(app.srcdir) / "api" / "modules"
    folder.mkdir(parents=True, exist_ok=True)
    modules = all_modules()
    public = public_names(modules)
    pages = {name: _module_page(name, public) for name in modules}
    tops = [m for m in modules if "." not in m]
    pages["index"] = "\n".join([
        "Module index", "============", "",
        "Every module of the three packages, by where it is defined. The objects a user imports from a",
        "package (its ``__all__``) are documented under that public path and linked from their module.", "",
        ".. toctree::", "   :maxdepth: 1", "", *[f"   {m}" for m in tops], ""])
    for stale in folder.glob("*.rst"):
        if stale.stem not in pages:
            stale.unlink()
    for stem, text in pages.items():
        path = folder / f"{stem}.rst"
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def _doc_comment(name: str, value: Any) -> list[str]:
    """The doc comment (a string after the assignment) of the constant ``name`` where it is assigned."""
    from sphinx.pycode import ModuleAnalyzer

    for module_name in all_modules():
        module = importlib.import_module(module_name)
        if getattr(module, name, None) is value:
            docs = ModuleAnalyzer.for_module(module_name).find_attr_docs()
            if ("", name) in docs:
                return list(docs[("", name)])
    return []


def docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """The house style, then Napoleon, except on attributes and properties: Napoleon would read the text
    before a first colon there ("True when ...: ...") as a type."""
    from sphinx.ext.napoleon import _process_docstring

    if what == "data" and lines and "\n".join(lines).strip() == (inspect.getdoc(type(obj)) or "").strip():
        lines[:] = _doc_comment(name.rpartition(".")[2], obj)  # not dict's own docstring
    house_style(app, what, name, obj, options, lines)
    if what not in ("attribute", "property", "data"):
        _process_docstring(app, what, name, obj, options, lines)


_SCRAPED: set[int] = set()


def figure_scraper(block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any], **kwargs: Any) -> str:
    """Save every ``Figure`` an example's variables hold that pyplot does not manage (once each). Listed
    before ``"matplotlib"`` in ``image_scrapers``, so that pyplot's figures are still managed when seen."""
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    rst = []
    for value in list(block_vars["example_globals"].values()):
        if not isinstance(value, Figure) or id(value) in _SCRAPED:
            continue
        _SCRAPED.add(id(value))  # a pyplot figure is the matplotlib scraper's (this one runs first)
        if getattr(value.canvas, "manager", None) is None:
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=100)
            rst.append(figure_rst([path], gallery_conf["src_dir"]))
    return "".join(rst)


def _get_sg_image_scraper() -> Any:
    """sphinx-gallery's hook: ``"image_scrapers": ("matplotlib", "mrctrl_docs")`` in conf.py."""
    return figure_scraper


def check_public_api(app: Sphinx, env: BuildEnvironment) -> None:
    """Every name of the three packages' ``__all__`` has an entry in the reference."""
    objects = env.get_domain("py").objects
    missing = [f"{package}.{name}" for package in PACKAGES for name in importlib.import_module(package).__all__
               if f"{package}.{name}" not in objects]
    if missing:
        logger.warning("public names without an API reference entry (add them to docs/api/): %s",
                       ", ".join(missing), type="mrctrl", subtype="api")


def _forget_aliases(app: Sphinx, env: BuildEnvironment) -> None:
    """The alias map is built from the objects of this build, not kept in the pickled environment."""
    env.__dict__.pop("_mrctrl_aliases", None)


def setup(app: Sphinx) -> dict[str, Any]:
    from sphinx.ext.napoleon import _process_docstring

    app.setup_extension("sphinx.ext.napoleon")
    for listener in list(app.events.listeners.get("autodoc-process-docstring", [])):
        if listener.handler is _process_docstring:
            app.disconnect(listener.id)
    app.connect("autodoc-process-docstring", docstring)
    app.connect("builder-inited", write_module_pages)
    app.connect("missing-reference", public_path)
    app.connect("autodoc-process-bases", public_bases)
    app.connect("doctree-read", qualify_short_references)
    app.connect("env-check-consistency", check_public_api)
    app.connect("env-updated", _forget_aliases)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
