"""Validation of a results document against ``schema.json`` (JSON Schema draft 2020-12).

``validate(doc)`` uses the ``jsonschema`` package when it is installed and otherwise the small
validator below, which implements exactly the keywords ``schema.json`` uses: ``$ref`` (local),
``type``, ``enum``, ``const``, ``properties``, ``required``, ``additionalProperties``,
``items``, ``minItems``, ``maxProperties``, ``minimum``, ``allOf`` and ``if``/``then``.
"""

from __future__ import annotations

import json
from pathlib import Path

SCHEMA_PATH = Path(__file__).with_name("schema.json")

_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
}


class SchemaError(ValueError):
    """The document does not match the schema; ``errors`` lists every mismatch."""

    def __init__(self, errors: list[str]) -> None:
        super().__init__(f"{len(errors)} schema error(s): " + "; ".join(errors[:5]))
        self.errors = errors


def load_schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def validate(doc: dict, schema: dict | None = None, use_jsonschema: bool = True) -> None:
    """Raise ``SchemaError`` unless ``doc`` matches the schema."""
    schema = load_schema() if schema is None else schema
    if use_jsonschema:
        try:
            import jsonschema
        except ImportError:
            pass
        else:
            validator = jsonschema.Draft202012Validator(schema)
            errors = [
                f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
                for e in validator.iter_errors(doc)
            ]
            if errors:
                raise SchemaError(errors)
            return
    errors = errors_of(doc, schema, schema, "")
    if errors:
        raise SchemaError(errors)


def errors_of(value, node: dict, root: dict, where: str) -> list[str]:
    """Every mismatch of ``value`` against the schema ``node`` (``root`` resolves $ref)."""
    if "$ref" in node:
        target = root
        for part in node["$ref"].removeprefix("#/").split("/"):
            target = target[part]
        return errors_of(value, target, root, where)
    at = where or "/"
    errs: list[str] = []
    if "type" in node:
        types = node["type"] if isinstance(node["type"], list) else [node["type"]]
        if not any(_TYPES[t](value) for t in types):
            return [f"{at}: {value!r} is not of type {types}"]
    if "enum" in node and value not in node["enum"]:
        errs.append(f"{at}: {value!r} is not one of {node['enum']}")
    if "const" in node and value != node["const"]:
        errs.append(f"{at}: {value!r} is not {node['const']!r}")
    if "minimum" in node and _TYPES["number"](value) and value < node["minimum"]:
        errs.append(f"{at}: {value!r} is less than {node['minimum']}")
    if isinstance(value, dict):
        props = node.get("properties", {})
        errs += [f"{at}: missing {k!r}" for k in node.get("required", []) if k not in value]
        if "maxProperties" in node and len(value) > node["maxProperties"]:
            errs.append(f"{at}: more than {node['maxProperties']} properties")
        extra = node.get("additionalProperties", True)
        for k, v in value.items():
            if k in props:
                errs += errors_of(v, props[k], root, f"{where}/{k}")
            elif extra is False:
                errs.append(f"{at}: unexpected property {k!r}")
            elif isinstance(extra, dict):
                errs += errors_of(v, extra, root, f"{where}/{k}")
    if isinstance(value, list):
        if "minItems" in node and len(value) < node["minItems"]:
            errs.append(f"{at}: fewer than {node['minItems']} items")
        if "items" in node:
            for i, v in enumerate(value):
                errs += errors_of(v, node["items"], root, f"{where}/{i}")
    for sub in node.get("allOf", []):
        errs += errors_of(value, sub, root, where)
    if "if" in node and not errors_of(value, node["if"], root, where):
        errs += errors_of(value, node.get("then", {}), root, where)
    return errs
