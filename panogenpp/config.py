"""Workflow configuration: config.yaml holds every key and its default; another config is an overlay
of what differs, merged onto it key by key (as Snakemake merges `--configfile`: mappings merge,
lists and values replace), and the result is validated against configs/schema.yaml, which requires
every key, so the library reads keys and never keeps a default of its own."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import jsonschema
import yaml

from .errors import PanogenError

ROOT = Path(__file__).resolve().parents[1]
DEFAULTS_PATH = ROOT / "config.yaml"
SCHEMA_PATH = ROOT / "configs" / "schema.yaml"


def _key(path) -> str:
    return ".".join(str(p) for p in path) or "(top level)"


def _non_finite(value, path=()):
    """(path, value) of the first NaN or infinite number in a config, or None. The schema cannot see
    them: NaN fails every comparison, so a `minimum` never fires on it."""
    if isinstance(value, float) and not math.isfinite(value):
        return path, value
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _non_finite(item, (*path, key))
        if found is not None:
            return found
    return None


def check_config(cfg: dict, where: str = "config") -> dict:
    """Raise one PanogenError naming the first bad key and what was expected."""
    bad = _non_finite(cfg)
    if bad is not None:
        raise PanogenError(f"{where}: {_key(bad[0])}: {bad[1]} is not a finite number; give a number")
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


HUB_ID = re.compile(r"[A-Za-z0-9][\w.-]*(/[A-Za-z0-9][\w.-]*)?")  # "name" or "owner/name"


def model_references(cfg: dict) -> dict[str, str]:
    """The config keys that name a model (a local folder or a hub id) the run will load, with their value."""
    refs = {"diffusion.text2img": cfg["diffusion"]["text2img"], "diffusion.inpaint": cfg["diffusion"]["inpaint"],
            "features.encoder": cfg["features"]["encoder"]}
    if cfg["captions"]["backend"] == "blip2":
        refs["captions.model"] = cfg["captions"]["model"]
    if cfg["features"]["logits"] == "imagenet":
        refs["features.logits_model"] = cfg["features"]["logits_model"]
    for where in ("sets", "extra_sets"):  # a set's own base models (PanoGen's inpainting model)
        for name, spec in cfg["generate"][where].items():
            refs.update({f"generate.{where}.{name}.models.{kind}": m for kind, m in spec.get("models", {}).items()})
    if cfg["agent"]["tokenizer"]["name"] is not None:
        refs["agent.tokenizer.name"] = cfg["agent"]["tokenizer"]["name"]
    for key in ("bert_init", "lxmert_init"):
        if cfg["agent"]["model"][key] is not None:
            refs[f"agent.model.{key}"] = cfg["agent"]["model"][key]
    return refs


def check_models(cfg: dict, where: str = "config", root: str | Path = ".") -> None:
    """One PanogenError for a model reference that can be neither: a folder that is missing, or a
    value no hub id can be. Found when the workflow starts, before Snakemake sees changed params and
    deletes a finished output (a 40,000-step adapter) only for its job to fail on the load.

    A value reads as a local path when it is a file, is absolute, starts with "." or "~", has more
    than two parts, or its first part is a folder here (models/tiny-sd: models/ exists); otherwise
    as a hub id, which only loading can check. A folder must hold what its key needs, of the right
    architecture (panogenpp.model_folders). quality.inception_weights, when given, must be a file."""
    from .model_folders import check_folder

    root = Path(root)
    for key, value in model_references(cfg).items():
        path = Path(value).expanduser()
        if not path.is_absolute():
            path = root / path
        if path.is_dir():
            check_folder(key, path, cfg, where)
            continue
        first = value.split("/", 1)[0]
        local = (path.exists() or not HUB_ID.fullmatch(value) or value.startswith((".", "~"))
                 or (root / first).is_dir())
        if local:
            what = "is a file, not a model folder" if path.exists() else "does not exist"
            raise PanogenError(f"{where}: {key}: {value!r} {what}; give the folder of a saved model "
                               "(from_pretrained's layout) or a model id such as owner/name")
    weights = cfg["quality"]["inception_weights"]
    if weights is not None and not (root / Path(weights).expanduser()).is_file():
        raise PanogenError(f"{where}: quality.inception_weights: {weights!r} is not a file; give pytorch-fid's "
                           "pt_inception-2015-12-05-6726825d.pth or null (the workflow's own encoder)")


def merge(base: dict, overlay: dict) -> dict:
    """base updated by overlay, recursively for mappings (Snakemake's own rule for --configfile)."""
    out = copy.deepcopy(base)
    for key, value in overlay.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def pick(section: dict, keys) -> dict:
    """The keys of a config section that one step reads: a rule's params hold these and no others, so a
    changed key reruns only the rules that read it. A dotted key picks one key of a subsection
    ("finetune.max_steps"); a plain one the key whole, subsections included."""
    out = {}
    for key in keys:
        head, _, rest = key.partition(".")
        out[head] = {**out.get(head, {}), **pick(section[head], [rest])} if rest else section[head]
    return out


# What each agent step reads of the agent section (panogenpp.agent; the rules pass exactly these). Every step
# that builds the agent (agent.training.build_agent) reads device, threads, max_objects, the model and
# finetune.max_steps (the walk's length, checked against the model's step embeddings); prediction also
# finetune.eval_batch_size. So a fine-tuning setting reruns the fine-tunings and what follows, not the pre-trainings.
_AGENT_BUILD = ("device", "threads", "max_objects", "model", "finetune.max_steps")
AGENT_KEYS = {
    "tokenizer": ("tokenizer",),
    "pretrain": (*_AGENT_BUILD, "pretrain"),
    "finetune": (*_AGENT_BUILD, "finetune"),
    "predict": (*_AGENT_BUILD, "finetune.eval_batch_size"),
}


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a key written twice in one mapping is an error: the plain
    loader keeps the last one silently (a second `views:` replaces the first whole)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise _DuplicateKey(key, seen[key], key_node.start_mark.line + 1)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


class _DuplicateKey(Exception):
    def __init__(self, key, first: int, second: int):
        super().__init__(key, first, second)
        self.key, self.first, self.second = key, first, second


def read_yaml(path: str | Path) -> dict:
    """A YAML mapping from a config file, or one PanogenError naming the file."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=_UniqueKeyLoader)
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
    except _DuplicateKey as exc:
        raise PanogenError(f"{path}: key {exc.key!r} is written twice in one mapping (lines {exc.first} and "
                           f"{exc.second}); keep one (YAML would keep the last silently)") from None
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


def with_options(cfg: dict, section: str, **options) -> dict:
    """cfg's section with the command-line options that were given (not None) put in, checked as the
    config is (a NaN or out-of-range option is one line naming it)."""
    given = {k: v for k, v in options.items() if v is not None}
    checked = check_config(merge(cfg, {section: given}), "command line")
    return checked[section]
