"""Workflow configuration: config.yaml holds every key and its default; another config is an overlay
of what differs, merged onto it key by key (as Snakemake merges `--configfile`: mappings merge,
lists and values replace), and the result is validated against configs/schema.yaml, which requires
every key, so the library reads keys and never keeps a default of its own."""

from __future__ import annotations

import copy
from pathlib import Path

import jsonschema
import yaml

from .errors import PanogenError

ROOT = Path(__file__).resolve().parents[1]
DEFAULTS_PATH = ROOT / "config.yaml"
SCHEMA_PATH = ROOT / "configs" / "schema.yaml"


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
        described = error.schema.get("properties", {}).get(missing, {}).get("description")
        raise PanogenError(f"{where}: missing key {_key([*error.absolute_path, missing])}"
                           f"{f' ({described})' if described else ''}")
    expected = error.schema.get("description")
    raise PanogenError(f"{where}: {key}: {error.message}" + (f" (expected: {expected})" if expected else ""))


def merge(base: dict, overlay: dict) -> dict:
    """base updated by overlay, recursively for mappings (Snakemake's own rule for --configfile)."""
    out = copy.deepcopy(base)
    for key, value in overlay.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def read_yaml(path: str | Path) -> dict:
    """A YAML mapping from a config file, or one PanogenError naming the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise PanogenError(f"{path}: config file not found") from None
    except IsADirectoryError:
        raise PanogenError(f"{path}: is a folder, not a config file") from None
    except UnicodeDecodeError:
        raise PanogenError(f"{path}: not a text file; give a YAML config") from None
    except OSError as exc:
        raise PanogenError(f"{path}: config file cannot be read ({exc.strerror}); check its permissions") from None
    except yaml.YAMLError as exc:
        raise PanogenError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise PanogenError(f"{path}: a config is a YAML mapping of keys, not a {type(data).__name__}")
    return data


def load_config(*overlays: str | Path) -> dict:
    """config.yaml with each overlay merged on in turn, validated (a complete config is an overlay too)."""
    cfg = read_yaml(DEFAULTS_PATH)
    for path in overlays:
        cfg = merge(cfg, read_yaml(path))
    return check_config(cfg, " + ".join(map(str, [DEFAULTS_PATH.name, *overlays])))


def dump_config(cfg: dict) -> str:
    """The resolved config as YAML, in its own key order (the order of sets is that of the tables' rows)."""
    return yaml.safe_dump(cfg, sort_keys=False)


def add_config_argument(ap) -> None:
    """--config: the overlays a command-line tool reads its settings from, as the workflow does."""
    ap.add_argument("--config", nargs="+", default=[], metavar="YAML",
                    help="config overlays merged onto config.yaml in order (default: config.yaml alone); "
                         "options given on the command line take precedence")


def with_options(section: dict, **options) -> dict:
    """A config section with the command-line options that were given (not None) put in."""
    return {**section, **{k: v for k, v in options.items() if v is not None}}
