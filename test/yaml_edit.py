"""Shared by the file-format tests: a copy of loaded YAML data with one field changed."""

from __future__ import annotations

from typing import Any


def mutated(data: dict, path: list, value: Any, delete: bool = False) -> dict:
    """``data`` (modified in place and returned) with the field at ``path`` (keys and list
    indices) set to ``value``, or deleted."""
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data
