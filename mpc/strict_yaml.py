"""One strict YAML reader for every file and value a user hands to rcvsim or mpc.

It lives in `mpc` because `mpc` must not import `rcvsim`; rcvsim's scenario loader imports it.
On top of PyYAML's safe loader it:

* accepts anchors, aliases and merge keys (`<<: *base`), but refuses a document that expands
  to more than MAX_EXPANDED_NODES values or MAX_DEPTH levels once every alias is replaced by
  what it names (an alias bomb of ten lines expands to 10^10 values), and a recursive alias;
* refuses duplicate mapping keys (PyYAML keeps the last one silently);
* caps nesting at MAX_DEPTH levels (deeper documents overflow the recursive composer);
* reads numbers in YAML 1.2 form too: `1e1`, `8e0`, `3e-2`, `1.0e5` are floats (under PyYAML's
  YAML 1.1 resolver they are strings);
* reads files as UTF-8 only, at most MAX_FILE_BYTES, and only regular files.

Every error is a YamlError whose message is one line: `<where>: <problem>[ at line N]`; a
syntax error says where (line and column) and the parser's reason.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from mpc.errors import MpcInputError

MAX_DEPTH = 64
# A scenario is a few hundred values; 100 000 is far beyond any and still small to walk.
MAX_EXPANDED_NODES = 100_000
MAX_FILE_BYTES = 1 << 20   # scenario and parameter files are a few kB

# YAML 1.2 core-schema floats that PyYAML's 1.1 resolver leaves as strings: an exponent without
# a dot in the mantissa (`1e1`) or without a sign (`1.0e5`).
_FLOAT_1_2 = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")


class YamlError(MpcInputError):
    """A YAML text or file is unusable; str(error) is one line `<where>: <problem>[ at line N]`,
    `problem` the part after `where`."""

    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")
        self.problem = problem


class _Refusal(yaml.YAMLError):
    def __init__(self, problem: str, mark) -> None:
        super().__init__(problem)
        self.problem = problem
        self.problem_mark = mark


class _StrictLoader(yaml.SafeLoader):
    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refusal(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        node = super().compose_document()
        if node is not None:
            _check_expansion(node)
        return node

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if isinstance(key_node, yaml.ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
                    key = self.construct_object(key_node, deep=True)
                    try:
                        duplicate = key in seen
                        seen.add(key)
                    except TypeError:    # an unhashable key; the base class reports it
                        continue
                    if duplicate:
                        raise _Refusal(f"duplicate key {_short(repr(key))}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _check_expansion(root: yaml.Node) -> None:
    """Refuse a composed document whose aliases expand beyond MAX_EXPANDED_NODES values or
    MAX_DEPTH levels, or refer to a node that contains them. An alias is the node it names,
    so the graph is walked once per distinct node (iteratively: its depth is not yet known)."""
    size: dict[int, tuple[int, int]] = {}       # id(node) -> (expanded values, expanded depth)
    open_nodes: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        children = _children(node)
        if children_done:
            open_nodes.discard(key)
            values = 1 + sum(size[id(c)][0] for c in children)
            depth = 1 + max((size[id(c)][1] for c in children), default=0)
            if values > MAX_EXPANDED_NODES:
                raise _Refusal(f"aliases expand it to more than {MAX_EXPANDED_NODES} values", node.start_mark)
            if depth > MAX_DEPTH:
                raise _Refusal(f"aliases nest it deeper than {MAX_DEPTH} levels", node.start_mark)
            size[key] = (values, depth)
            continue
        if key in size:
            continue
        if key in open_nodes:
            raise _Refusal("a recursive alias (a node that contains itself)", node.start_mark)
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in children if id(c) not in size)


def _unshared(value: Any) -> Any:
    """value with every mapping and list copied: PyYAML builds an aliased node once and puts
    the same object at each alias, so a `--set` on one place would change the others. The
    expansion is bounded by _check_expansion."""
    if isinstance(value, dict):
        return {k: _unshared(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unshared(v) for v in value]
    return value


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2, list("-+0123456789."))


def load_yaml_text(text: str, *, where: str) -> Any:
    """Parse one YAML document; raise YamlError('<where>: ...') if it is not acceptable."""
    try:
        return _unshared(yaml.load(text, Loader=_StrictLoader))  # noqa: S506 - a SafeLoader subclass
    except _Refusal as exc:
        raise YamlError(where, f"{exc.problem}{_line(exc.problem_mark)}") from None
    except yaml.YAMLError as exc:
        raise YamlError(where, _syntax_error(exc, text)) from None
    except (ValueError, OverflowError, TypeError) as exc:
        # A scalar PyYAML's constructors cannot build: a 5000-digit integer, 2001-13-45.
        raise YamlError(where, f"not valid YAML ({exc.__class__.__name__}: {_short(str(exc))})") from None


def read_yaml_file(path: Path | str, *, where: str | None = None, kind: str = "file") -> Any:
    """Read a regular UTF-8 file of at most MAX_FILE_BYTES and parse it with load_yaml_text.

    kind names the file in the "cannot read" message (e.g. "parameter file").
    """
    path = Path(path)
    where = where or str(path)
    try:
        info = os.stat(path)
    except OSError as exc:
        raise YamlError(where, f"cannot read {kind} ({exc.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        raise YamlError(where, "not a regular file")
    if info.st_size > MAX_FILE_BYTES:
        raise YamlError(where, f"{info.st_size} bytes; at most {MAX_FILE_BYTES} are read")
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise YamlError(where, f"cannot read {kind} ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise YamlError(where, f"more than {MAX_FILE_BYTES} bytes; at most {MAX_FILE_BYTES} are read")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlError(where, f"not UTF-8 text (byte {exc.start})") from None
    return load_yaml_text(text, where=where)


def _syntax_error(exc: yaml.YAMLError, text: str) -> str:
    """'not valid YAML at line 2, column 11: a tab ...': where the parser stopped and why, in
    its own words (a tab gets a plain one). A problem found past the last line (a quote or
    bracket never closed) is 'at the end of the file', with the line where that construct began."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if mark is None or not problem:
        return "not valid YAML"
    if "'\\t'" in problem:
        problem = "a tab, which YAML does not allow here (indent with spaces)"
    lines = text.count("\n") + (0 if text.endswith("\n") or not text else 1)
    where = "at the end of the file" if mark.line >= lines else f"at line {mark.line + 1}, column {mark.column + 1}"
    context, context_mark = getattr(exc, "context", None), getattr(exc, "context_mark", None)
    if context and context_mark is not None and context_mark.line != mark.line:
        problem += f" ({context} that starts at line {context_mark.line + 1})"
    return f"not valid YAML {where}: {_short(problem, 120)}"


def _line(mark) -> str:
    return f" at line {mark.line + 1}" if mark is not None else ""


def _short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[:limit] + "…"
