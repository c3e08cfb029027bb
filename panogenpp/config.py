"""Workflow configuration: YAML, validated against configs/schema.yaml at start-up."""

from __future__ import annotations

from pathlib import Path

import jsonschema
import yaml

from .errors import PanogenError

SCHEMA_PATH = Path(__file__).resolve().parents[1] / "configs" / "schema.yaml"


def _key(path) -> str:
    return ".".join(str(p) for p in path) or "(top level)"


def check_config(cfg: dict, where: str = "config") -> dict:
    """Raise one PanogenError naming the first bad key and what was expected."""
    schema = yaml.safe_load(SCHEMA_PATH.read_text())
    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(cfg))
    if error is None:
        return cfg
    key = _key(error.absolute_path)
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(allowed))
        raise PanogenError(f"{where}: unknown key {_key([*error.absolute_path, unknown[0]])!s}; "
                           f"allowed here: {', '.join(allowed)}")
    if error.validator == "required":
        missing = [k for k in error.validator_value if k not in error.instance][0]
        raise PanogenError(f"{where}: missing key {_key([*error.absolute_path, missing])}"
                           f"{' (' + error.schema['properties'][missing].get('description', '') + ')' if error.schema.get('properties', {}).get(missing, {}).get('description') else ''}")
    expected = error.schema.get("description")
    raise PanogenError(f"{where}: {key}: {error.message}" + (f" (expected: {expected})" if expected else ""))


def load_config(path: str | Path) -> dict:
    path = Path(path)
    try:
        cfg = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise PanogenError(f"{path}: config file not found") from None
    except yaml.YAMLError as exc:
        raise PanogenError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return check_config(cfg if cfg is not None else {}, str(path))
