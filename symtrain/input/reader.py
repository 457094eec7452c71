"""Strict reading of a YAML input file (train or study).

YAML as people write it, but nothing that lets a small file mean something unintended or
exhaust the machine:

* the file is UTF-8 text (a BOM is accepted) of at most ``MAX_FILE_BYTES``;
* a key appears once per mapping (PyYAML keeps the last one silently);
* keys are names or integer indices, never ``true``/``null``/lists;
* nesting is at most ``MAX_YAML_DEPTH`` deep and the document, with its aliases expanded,
  has at most ``MAX_YAML_NODES`` nodes (a "billion laughs" file is refused in
  milliseconds instead of expanding); recursive aliases are refused.

Every refusal is an :class:`~symtrain.core.errors.InputError` naming the file and line.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from symtrain.core.errors import InputError
from symtrain.core.limits import MAX_FILE_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES

__all__ = ["read_yaml"]


class _Refused(Exception):
    def __init__(self, mark, message):
        self.line = None if mark is None else mark.line + 1
        super().__init__(message)


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader with a depth limit while composing and unique, simple keys."""

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _Refused(self.peek_event().start_mark,
                               f"nested deeper than {MAX_YAML_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if not isinstance(node, yaml.MappingNode):
            return super().construct_mapping(node, deep)
        seen = {}
        for key_node, _ in node.value:      # the keys as written (a merge ``<<`` may be overridden)
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, bool) or not isinstance(key, (str, int)):
                raise _Refused(key_node.start_mark,
                               f"a key must be a name or an integer index, got {key!r}")
            if key in seen:
                raise _Refused(key_node.start_mark,
                               f"duplicate key {key!r} (first given at line {seen[key]})")
            seen[key] = key_node.start_mark.line + 1
        self.flatten_mapping(node)
        return super().construct_mapping(node, deep)


def _expanded_size(root) -> int:
    """Nodes of the document with every alias expanded, in time linear in the node graph."""
    memo: dict[int, int] = {}
    active: set[int] = set()

    def size(node) -> int:
        k = id(node)
        if k in memo:
            return memo[k]
        if k in active:
            raise _Refused(node.start_mark, "a recursive alias (a node that contains itself)")
        active.add(k)
        if isinstance(node, yaml.SequenceNode):
            n = 1 + sum(size(c) for c in node.value)
        elif isinstance(node, yaml.MappingNode):
            n = 1 + sum(size(a) + size(b) for a, b in node.value)
        else:
            n = 1
        active.discard(k)
        memo[k] = n
        if n > MAX_YAML_NODES:
            raise _Refused(node.start_mark, f"the document expands to more than {MAX_YAML_NODES} "
                                            "values (aliases included)")
        return n

    return size(root)


def read_yaml(path, what: str = "input file"):
    """Read and parse one YAML file strictly; returns plain Python data."""
    file = Path(path)
    try:
        if not file.is_file():
            raise InputError(file, "", "file not found" if not file.exists() else "not a file")
        size = file.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError(file, "", f"{size / 2 ** 20:.1f} MiB; an {what} may be at most "
                                       f"{MAX_FILE_BYTES / 2 ** 20:g} MiB")
        data = file.read_bytes()
    except OSError as err:
        raise InputError(file, "", f"cannot read: {err.strerror}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise InputError(file, "", f"not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start}); "
                                   "save the file as UTF-8") from None
    if "\x00" in text:
        raise InputError(file, "", "not a text file (it contains NUL bytes)")
    loader = None
    try:
        loader = _StrictLoader(text)
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_size(node)
        return loader.construct_document(node)
    except _Refused as err:
        where = f"line {err.line}: " if err.line else ""
        raise InputError(file, "", f"{where}{err}") from None
    except yaml.YAMLError as err:
        raise InputError(file, "", f"not valid YAML: {' '.join(str(err).split())}") from None
    except RecursionError:
        raise InputError(file, "", f"nested deeper than {MAX_YAML_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()
