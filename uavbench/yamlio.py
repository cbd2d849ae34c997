"""Strict YAML for scenario and profile files: ``yaml.safe_load`` that refuses a repeated key.

PyYAML keeps the last of two equal keys of a mapping without a word, so a file with
``system:`` twice, or ``episode: {slots: 5, slots: 7}``, would load as if the earlier
block were not there. :func:`safe_load_unique` parses with a subclass of
``yaml.SafeLoader`` (the same safe tags, nothing else) that raises
``yaml.constructor.ConstructorError`` naming the key and its line instead. Keys brought
in by a merge (``<<: *anchor``) may still be overridden, as YAML intends.
"""

from __future__ import annotations

import yaml

MERGE_TAG = "tag:yaml.org,2002:merge"


class UniqueKeySafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` whose mappings refuse a key written twice."""


def _construct_unique_mapping(loader: UniqueKeySafeLoader, node, deep: bool = False):
    seen: dict = {}
    for key_node, _ in node.value:
        if key_node.tag == MERGE_TAG:
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.setdefault(key, key_node)
        except TypeError:  # an unhashable key: the base constructor reports it
            continue
        if first is not key_node:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found key {key!r} a second time (first on line {first.start_mark.line + 1})",
                key_node.start_mark,
            )
    return loader.construct_mapping(node, deep=deep)


UniqueKeySafeLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping
)


def safe_load_unique(text: str):
    """``yaml.safe_load(text)``, refusing a mapping that repeats a key (module doc); a
    document nested deeper than Python's recursion limit is a ``yaml.YAMLError`` too."""
    try:
        return yaml.load(text, Loader=UniqueKeySafeLoader)  # noqa: S506 - a SafeLoader subclass
    except RecursionError:
        raise yaml.YAMLError("the document is nested too deeply to load") from None
