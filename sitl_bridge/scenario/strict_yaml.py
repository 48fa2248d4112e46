"""Strict YAML for scenario files."""

from __future__ import annotations

import re
from typing import Any

import yaml
from yaml.events import MappingStartEvent, ScalarEvent, SequenceStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode

from sitl_bridge.scenario.errors import ROOT, KeyPath, ScenarioError, format_path

_YAML_PREFIX = "tag:yaml.org,2002:"
_MERGE_TAG = _YAML_PREFIX + "merge"


def _where(mark: yaml.Mark | None) -> str:
    return "" if mark is None else f"line {mark.line + 1}, column {mark.column + 1}"


def _without_base_60() -> dict[Any, list[tuple[str, re.Pattern[str]]]]:
    """SafeLoader's implicit resolvers without YAML 1.1's base-60 numbers (``1:30`` is 90
    there): such a value stays a string, which the validation rejects as not a number."""
    out: dict[Any, list[tuple[str, re.Pattern[str]]]] = {}
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items():
        kept = []
        for tag, regexp in resolvers:
            if tag in (_YAML_PREFIX + "int", _YAML_PREFIX + "float"):
                lines = regexp.pattern.split("\n")
                pattern = "\n".join(ln for ln in lines if "(?::[0-5]?[0-9])+" not in ln)
                if lines[-1] != pattern.split("\n")[-1]:  # the last alternative closed the group
                    pattern += ")$"
                regexp = re.compile(pattern, regexp.flags)
            kept.append((tag, regexp))
        out[first] = kept
    return out


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects explicit tags and duplicate keys, reads no base-60 numbers, and
    remembers where each mapping node sits in the document so that errors can name its key
    path."""

    yaml_implicit_resolvers = _without_base_60()

    def __init__(self, stream: str, source: str) -> None:
        super().__init__(stream)
        self.source = source
        self._stack: list[KeyPath] = [()]
        self._node_paths: dict[int, KeyPath] = {}

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        here = self._stack[-1]
        if parent is None or index is None:  # the document root, or a mapping key
            path = here
        elif isinstance(index, int):  # a sequence item
            path = (*here, index)
        else:  # a mapping value; index is its key node
            key = index.value if isinstance(index, ScalarNode) else "?"
            path = (*here, key)
        event = self.peek_event()
        if (
            isinstance(event, ScalarEvent | SequenceStartEvent | MappingStartEvent)
            and event.tag is not None
        ):
            tag = event.tag
            if tag.startswith(_YAML_PREFIX):
                tag = "!!" + tag[len(_YAML_PREFIX) :]
            raise ScenarioError(
                self.source,
                format_path(path),
                f"explicit YAML tag {tag!r} at {_where(event.start_mark)} is not allowed "
                "(scenario files use plain YAML values only)",
            )
        self._stack.append(path)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._stack.pop()
        self._node_paths.setdefault(id(node), path)
        return node

    def construct_mapping(self, node: Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, MappingNode):
            seen: dict[Any, yaml.Mark] = {}
            path = self._node_paths.get(id(node), ())
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable key; SafeLoader reports it
                    continue
                if first is not None:
                    raise ScenarioError(
                        self.source,
                        format_path((*path, str(key))),
                        f"duplicate key {key!r} at {_where(key_node.start_mark)} "
                        f"(first at {_where(first)})",
                    )
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x84\x86-\x9f\ufffe\uffff]")


def load_yaml(text: str, source: str) -> Any:
    bad = _CONTROL.search(text)
    if bad is not None:  # the YAML reader would raise before any error handling
        line = text.count("\n", 0, bad.start()) + 1
        column = bad.start() - (text.rfind("\n", 0, bad.start()) + 1) + 1
        raise ScenarioError(
            source,
            ROOT,
            f"control character U+{ord(bad.group()):04X} at line {line}, column {column} "
            "(scenario files are plain text)",
        )
    loader = None
    try:
        loader = _StrictLoader(text, source)
        return loader.get_single_data()
    except ScenarioError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        reason = f"invalid YAML at {_where(mark)}: {exc.problem or exc.context}"
        if exc.context and exc.problem:
            reason += f" ({exc.context}"
            if exc.context_mark is not None:
                reason += f" at {_where(exc.context_mark)}"
            reason += ")"
        raise ScenarioError(source, ROOT, reason) from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScenarioError(source, ROOT, f"invalid YAML: {first}") from None
    except RecursionError:
        raise ScenarioError(source, ROOT, "invalid YAML: nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # e.g. an impossible date like 2024-02-30
        raise ScenarioError(source, ROOT, f"invalid YAML value: {exc}") from None
    finally:
        if loader is not None:
            loader.dispose()
