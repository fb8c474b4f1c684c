"""Reading and writing preset YAML: a safe loader that remembers lines, and its limits.

Files are read with a safe loader only (no YAML tags that build objects); duplicate
keys, over-long numbers, lone surrogates, recursive aliases and alias bombs are refused
before anything is built, and every error names the line (and the field path where
there is one). What the data *means* is checked by the section schemas
(:mod:`nrotor_core.config`) and :mod:`nrotor_core.preset`.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import yaml

from .errors import PresetError
from .files import FileRefused, read_regular_file

#: Largest preset file accepted [bytes] (files, uploads and text alike).
MAX_PRESET_BYTES = 1 << 20
#: most YAML nodes a preset may expand to, counting every alias at each use (a shipped
#: preset has a few hundred): refuses "billion laughs" alias bombs in linear time
MAX_EXPANDED_NODES = 100_000
#: longest number literal [characters]; Python refuses ints over 4300 digits with ValueError
MAX_NUMBER_CHARS = 100
_SURROGATE = re.compile("[\ud800-\udfff]")
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
_PATH_TOKEN = re.compile(r'([^.\[\]"]+)|\[(\d+)\]|\[("(?:[^"\\]|\\.)*")\]')


_MISSING = object()


class LineDict(dict):
    """A mapping that remembers the line of each key."""

    lines: dict


class LineList(list):
    """A sequence that remembers the line of each item."""

    lines: list


class _Loader(yaml.SafeLoader):
    """Safe loader that records lines and reads ``1e-5`` as a float."""


def _construct_mapping(loader, node):
    loader.flatten_mapping(node)
    out = LineDict()
    out.lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise PresetError("a mapping key must be plain text", line=key_node.start_mark.line + 1) from None
        out[key] = loader.construct_object(value_node, deep=True)
        out.lines[key] = key_node.start_mark.line + 1
    return out


def _construct_sequence(loader, node):
    out = LineList(loader.construct_object(child, deep=True) for child in node.value)
    out.lines = [child.start_mark.line + 1 for child in node.value]
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))


class _Dumper(yaml.SafeDumper):
    """Safe dumper that knows ``1e-5`` is a float too, so it quotes text such as ``'0E0'``."""


_Dumper.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))


# ------------------------------------------------------------ checks on nodes
def _check_nodes(root) -> None:
    """Check the composed YAML before anything is built (errors name the field path and line).

    Rejects a key given twice in one mapping, a number literal longer than
    :data:`MAX_NUMBER_CHARS`, text with lone UTF-16 surrogates (not encodable: a dashboard
    could not send it to a browser), a recursive alias (a value that contains itself) and
    documents whose aliases expand to more than :data:`MAX_EXPANDED_NODES` nodes. Each
    node is visited once, however often it is aliased.
    """
    size = {}  # id(node) -> nodes it expands to; 0 while its children are being visited
    stack = [(root, "", False)]
    while stack:
        node, path, done = stack.pop()
        key = id(node)
        if done:
            size[key] = 1 + sum(size[id(c)] for c, _ in _children(node))
            if size[key] > MAX_EXPANDED_NODES:
                raise PresetError(f"the YAML expands to more than {MAX_EXPANDED_NODES} values (aliases used "
                                  "inside aliases?)", path or None, node.start_mark.line + 1)  # fmt: skip
            continue
        if key in size:
            continue
        size[key] = 0
        if isinstance(node, yaml.ScalarNode):
            _check_scalar(node, path)
            size[key] = 1
            continue
        if isinstance(node, yaml.MappingNode):
            _check_keys(node, path)
        stack.append((node, path, True))
        for child, child_path in _children(node, path):
            if size.get(id(child)) == 0:  # visited and not done: an ancestor of this node
                raise PresetError("a recursive alias: this value refers to a value that contains it",
                                  child_path or None, child.start_mark.line + 1)  # fmt: skip
            if id(child) not in size:
                stack.append((child, child_path, False))


def _check_keys(node, path) -> None:
    seen = {}
    for key_node, _value in node.value:
        k = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
        mark = key_node.start_mark
        if k is not None and k in seen:
            raise PresetError(
                f"duplicate key '{k}' (first given on line {seen[k].line + 1}, column "
                f"{seen[k].column + 1}; again at column {mark.column + 1})",
                f"{path}.{k}" if path else str(k),
                mark.line + 1,
            )
        seen[k] = mark


def _children(node, path=""):
    if isinstance(node, yaml.MappingNode):
        out = []
        for key_node, value_node in node.value:
            k = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            where = f"{path}.{k}" if path else str(k)
            out += [(key_node, where), (value_node, where)]
        return out
    if isinstance(node, yaml.SequenceNode):
        return [(child, f"{path}[{i}]") for i, child in enumerate(node.value)]
    return []


def _check_scalar(node, path) -> None:
    line = node.start_mark.line + 1
    if node.tag.endswith((":int", ":float")) and len(node.value) > MAX_NUMBER_CHARS:
        raise PresetError(f"a number of {len(node.value)} characters; at most {MAX_NUMBER_CHARS} are accepted",
                          path or None, line)  # fmt: skip
    bad = _SURROGATE.search(node.value)
    if bad:
        raise PresetError(f"the text contains the lone surrogate U+{ord(bad.group()):04X}, which is not a "
                          "character; use the character itself (UTF-8)", path or None, line)  # fmt: skip


def _path_at(root, mark) -> str | None:
    """The field path of the node that starts at ``mark`` (for the constructor's errors)."""
    if root is None or mark is None:
        return None
    seen = set()
    stack = [(root, "")]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        m = node.start_mark
        if (m.line, m.column) == (mark.line, mark.column) and path:
            return path
        stack.extend(_children(node, path))
    return None


# ---------------------------------------------------------------- reading
def _line_of_offset(text: str | bytes, offset: int) -> int:
    newline = b"\n" if isinstance(text, bytes) else "\n"
    return text.count(newline, 0, offset) + 1


def parse_yaml(text: str | bytes):
    """Parse preset text safely; YAML errors become :class:`PresetError` with the line."""
    if isinstance(text, bytes):
        if len(text) > MAX_PRESET_BYTES:
            raise PresetError(f"the file is {len(text)} bytes; presets may be at most {MAX_PRESET_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as err:
            raise PresetError(f"the file is not UTF-8 text ({err.reason} at byte {err.start})",
                              line=_line_of_offset(err.object, err.start)) from None  # fmt: skip
    if len(text) > MAX_PRESET_BYTES:
        raise PresetError(f"the text is {len(text)} characters; presets may be at most {MAX_PRESET_BYTES}")
    node = None
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check_nodes(node)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except RecursionError:
        raise PresetError(f"the YAML is nested too deeply (more than {sys.getrecursionlimit() // 4} levels)") from None
    except yaml.constructor.ConstructorError as err:
        raise _constructor_error(err, node) from None
    except yaml.reader.ReaderError as err:
        what = f"the character U+{err.character:04X}" if isinstance(err.character, int) else "a character"
        raise PresetError(f"{what} is not allowed in YAML text (control characters other than tab and "
                          "newline are not)", line=_line_of_offset(text, err.position)) from None  # fmt: skip
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark else None
        problem = getattr(err, "problem", None) or str(err)
        raise PresetError(f"not valid YAML: {problem}", line=line) from None


def _constructor_error(err, root) -> PresetError:
    mark = err.problem_mark
    line = mark.line + 1 if mark else None
    # a bad merge key is already gone from the tree when PyYAML complains: name its mapping
    path = _path_at(root, mark) or _path_at(root, err.context_mark)
    problem = err.problem or ""
    if "for merging" in problem:
        return PresetError("a merge key '<<' must be followed by a mapping (or a list of mappings) to merge in, "
                           f"{problem.split('but ')[-1]}", path, line)  # fmt: skip
    if "recursive" in problem:
        return PresetError("a recursive alias: this value refers to a value that contains it", path, line)
    return PresetError(f"YAML tags that construct objects are not allowed ({problem})", path, line)


def read_preset_bytes(path) -> bytes:
    """The bytes of the preset file ``path``: a regular file of at most :data:`MAX_PRESET_BYTES`.

    A named pipe, a device (``/dev/zero``), a socket or a directory is refused at once
    (reading one could block forever or never end), and at most ``MAX_PRESET_BYTES + 1``
    bytes are ever read.

    Raises
    ------
    PresetError
        With ``source`` the file name.
    """
    p = Path(path)
    try:
        return read_regular_file(p, MAX_PRESET_BYTES)
    except FileRefused as err:
        if err.reason == "not regular":
            raise PresetError(f"is {err.detail}; a preset must be a regular file", source=str(p)) from None
        if err.reason == "too large" and err.size is not None:
            raise PresetError(f"the file is {err.size} bytes; presets may be at most {MAX_PRESET_BYTES}",
                              source=str(p)) from None  # fmt: skip
        if err.reason == "too large":
            raise PresetError(f"the file is larger than {MAX_PRESET_BYTES} bytes, the most a preset may be",
                              source=str(p)) from None  # fmt: skip
        raise PresetError(f"cannot read the preset ({err.detail})", source=str(p)) from None


def line_of(tree, path: str) -> int | None:
    """The YAML line of ``path`` in a parsed tree, or of its nearest parent.

    ``path`` as the schemas write it (:func:`nrotor_core.validation.child_path`):
    ``vehicle.rotors[2].x``, with a key that is not a plain name quoted,
    ``vehicle["ma.ss"]`` (a key read as a number or null is found by its text).
    """
    line = None
    node = tree
    for name, index, quoted in _PATH_TOKEN.findall(path or ""):
        if isinstance(node, LineList):
            if not index or int(index) >= len(node):
                break
            key = int(index)
        elif isinstance(node, LineDict):  # [3] in an index map ({3: ...}), a name, or a quoted key
            text = name or (json.loads(quoted) if quoted else index)
            wanted = int(index) if index else text
            key = wanted if wanted in node else next((k for k in node if str(k) == text), _MISSING)
            if key is _MISSING:
                break
        else:
            break
        line = node.lines[key]
        node = node[key]
    return line


# ---------------------------------------------------------------- writing
def dump_yaml(data) -> str:
    """YAML text of plain data (what :func:`parse_yaml` reads back unchanged)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100)
