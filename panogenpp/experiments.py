"""The experiments behind the result tables, as names the rules can wire.

Table 1 (R2R) and Table 2 (R4R) compare a DUET agent trained without augmentation against agents
trained with each configured generated set (`generate.sets`). The ablations vary one thing each:
the replacement ratio p (Table 3), the inpainting mask strategy (Table 4), the number of panoramas
the adapters are trained on (Table 5) and the LoRA rank (Figure 6). Each varied generation becomes a
generated set of its own and each varied training an experiment of its own, so every one of them is
an ordinary chain of files (adapters -> generated views -> features -> agent -> scores) that
Snakemake builds, reruns and resumes like the main rows.

Names (they become paths and wildcards, so they are [A-Za-z0-9-] only):
  generated set      the config's sets (generate.sets, the tables' rows, and generate.extra_sets, built
                     only when a target asks for one or experiments.extra_rows makes it a row: the
                     study's controls, panogenpp.controls), plus "{base}-{MASK}" (mask ablation, e.g. inpaint-SRM),
                     "{base}-r{rank}" and "{base}-n{panoramas}" (adapter ablations, e.g. outpaint-r4)
  adapter variant    "r{rank}" / "n{panoramas}": adapters trained with that one setting changed
  experiment         "none" (no generated set) or "{set}-p{percent}", e.g. outpaint-p50
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

from .errors import PanogenError

MASKS = ("PRM", "SRM", "ERM", "HIM")
TABLES = ("r2r", "replace", "mask", "panoramas", "rank")


class ResultTable(NamedTuple):
    """One result table of rules/tables.smk ({results}/{name}.csv)."""
    task: str  # the agents' task: R2R, R4R, CVDN or REVERIE (their scores under {results}/agent/{task}/)
    rows: str  # which rows, one of TABLES (table_rows): "r2r" for the main tables, else an ablation's
    sanity: bool  # whether the random-walk and shortest-path-oracle rows follow the agents'


def result_tables() -> dict[str, ResultTable]:
    """Every result table by file name: Table 1 (R2R), Table 2 (R4R), CVDN's and REVERIE's, and the
    ablations' (on R2R, without the sanity rows)."""
    main = {f"{task.lower()}_table": ResultTable(task, "r2r", True) for task in ("R2R", "R4R", "CVDN", "REVERIE")}
    return {**main, **{f"ablation_{t}": ResultTable("R2R", t, False) for t in TABLES if t != "r2r"}}


def percent(p: float) -> int:
    value = round(100 * float(p))
    if not 0 <= value <= 100 or abs(value - 100 * float(p)) > 1e-6:
        raise PanogenError(f"config: experiments: replacement ratio {p!r} must be a whole percent in [0, 1]")
    return value


def adapter_variants(cfg: dict) -> dict[str, dict]:
    """Adapter variant name -> the adapt settings it overrides."""
    ab = cfg["experiments"]["ablations"]
    out = {f"r{r}": {"rank": r, "alpha": r} for r in ab["rank"]}
    out.update({f"n{n}": {"max_panoramas": n} for n in ab["max_panoramas"]})
    return out


SET_OVERRIDES = ("mask_strategy", "canvas", "loop_closure", "paste_back")  # generate.* keys a set may set itself
DIFFUSION_SETTINGS = ("inpaint", "outpaint")  # drawn by the diffusion models (rules/generate.smk)
CONTROL_SETTINGS = ("restyle", "shuffle")  # the controls' (panogenpp.controls, rules/controls.smk)


@dataclass(frozen=True)
class GeneratedSet:
    """One generated set: a spec of generate.sets / generate.extra_sets, or an ablation's variant of one."""
    setting: str  # inpaint | outpaint (the diffusion models) | restyle | shuffle (the controls)
    adapters: bool  # generated with the LoRA adapters (a control: false)
    label: str  # its row name in the tables (the config's label, else its name)
    mask_strategy: str | None = None  # the generate keys it sets itself (SET_OVERRIDES); None: generate.*'s
    canvas: str | None = None
    loop_closure: bool | None = None
    paste_back: bool | None = None
    schedulers: dict = field(default_factory=dict)  # model kind -> scheduler class, where it sets its own
    models: dict = field(default_factory=dict)  # model kind -> its own base model in place of diffusion.*
    adapter: str | None = None  # an adapter ablation's variant name (r4, n8); None: the main adapters

    @classmethod
    def from_spec(cls, name: str, spec: dict) -> GeneratedSet:
        return cls(**{"label": name, "adapters": False, **spec})

    def overrides(self) -> dict:
        """The generate keys it sets itself, with their values."""
        return {k: getattr(self, k) for k in SET_OVERRIDES if getattr(self, k) is not None}


def configured_sets(cfg: dict) -> dict[str, dict]:
    """generate.sets (the tables' rows) and generate.extra_sets (built on request), by name."""
    main, extra = cfg["generate"]["sets"], cfg["generate"]["extra_sets"]
    both = sorted(set(main) & set(extra))
    if both:
        raise PanogenError(f"config: generate.extra_sets: {', '.join(both)} is also in generate.sets; "
                           "name each set in one of them")
    return {**main, **extra}


def table_sets(cfg: dict) -> list[str]:
    """The generated sets that are rows of the main tables (Tables 1 and 2, CVDN's, REVERIE's) and of
    Table 6: generate.sets, then the extra sets experiments.extra_rows names (the study's controls)."""
    extra = cfg["generate"]["extra_sets"]
    for name in cfg["experiments"]["extra_rows"]:
        if name not in extra:
            raise PanogenError(f"config: experiments.extra_rows: {name!r} is not a set of generate.extra_sets "
                               f"({', '.join(extra)}); name one of them or remove it")
    return [*cfg["generate"]["sets"], *cfg["experiments"]["extra_rows"]]


def set_settings(cfg: dict, spec: GeneratedSet) -> tuple[dict, dict]:
    """A generated set's (generate section, diffusion section): config.yaml's, with what the set
    overrides (generate.sets.NAME: mask_strategy, canvas, loop_closure, paste_back, schedulers per
    model kind, models per kind, e.g. PanoGen's own inpainting model)."""
    gen = {**cfg["generate"], **spec.overrides()}
    gen["schedulers"] = {**cfg["generate"]["schedulers"], **spec.schedulers}
    return gen, {**cfg["diffusion"], **spec.models}


def generated_sets(cfg: dict) -> dict[str, GeneratedSet]:
    """Every generated set a target can ask for: the configured ones first (in config order, the
    extra sets after the tables'), then the ablation sets."""
    main = cfg["generate"]["sets"]
    configured = configured_sets(cfg)
    for name, spec in configured.items():
        where = "sets" if name in main else "extra_sets"
        if spec["setting"] in DIFFUSION_SETTINGS and "adapters" not in spec:
            raise PanogenError(f"config: generate.{where}.{name}: a {spec['setting']} set needs adapters: "
                               "true or false")
        if spec["setting"] in CONTROL_SETTINGS and set(spec) - {"setting", "label"}:
            raise PanogenError(f"config: generate.{where}.{name}: a {spec['setting']} control has a setting and "
                               f"a label only, not {', '.join(sorted(set(spec) - {'setting', 'label'}))}; remove them")
        if spec.get("adapters") and "models" in spec:  # an adapter fits the base model it was trained on only
            raise PanogenError(f"config: generate.{where}.{name}: an adapted set generates with the adapted base "
                               "models (diffusion.text2img / diffusion.inpaint); remove its models or set "
                               "adapters: false")
    sets = {name: GeneratedSet.from_spec(name, spec) for name, spec in configured.items()}
    ab = cfg["experiments"]["ablations"]
    base = ab["set"]
    if base not in main or not sets[base].adapters:
        raise PanogenError(f"config: experiments.ablations.set {base!r} must name an adapted set of "
                           f"generate.sets ({', '.join(n for n in main if sets[n].adapters)})")
    mask_base = ab["mask_set"]
    if mask_base not in main or main[mask_base]["setting"] != "inpaint":
        raise PanogenError(f"config: experiments.ablations.mask_set {mask_base!r} must name an inpainting set "
                           "of generate.sets")
    default_mask = set_settings(cfg, sets[mask_base])[0]["mask_strategy"]
    for m in ab["mask_strategy"]:
        if m != default_mask:
            sets[f"{mask_base}-{m}"] = replace(sets[mask_base], mask_strategy=m, label=f"{mask_base} {m}")
    for variant in adapter_variants(cfg):
        sets[f"{base}-{variant}"] = replace(sets[base], adapter=variant, label=f"{base} {variant}")
    return sets


def experiment_id(gen_set: str | None, p: float) -> str:
    return "none" if gen_set is None else f"{gen_set}-p{percent(p)}"


def set_experiment(cfg: dict, gen_set: str) -> str:
    """The experiment of a set fine-tuned at its own p (experiments.augment) or experiments.replace_prob."""
    return experiment_id(gen_set, augment(cfg, gen_set).get("replace_prob", cfg["experiments"]["replace_prob"]))


def table_rows(cfg: dict, table: str) -> list[tuple[str, str]]:
    """(row label, experiment id) of one table, in row order."""
    ex, sets = cfg["experiments"], generated_sets(cfg)
    ab, p = ex["ablations"], ex["replace_prob"]
    if table == "r2r":
        return [("DUET", "none")] + [(sets[s].label, set_experiment(cfg, s)) for s in table_sets(cfg)]
    if table == "replace":
        return [(f"p = {q:g}", experiment_id(ab["set"], q)) for q in ab["replace_prob"]]
    if table == "mask":  # a mask the inpainting adapter never trained on says so in its row
        default = set_settings(cfg, sets[ab["mask_set"]])[0]["mask_strategy"]
        seen = cfg["adapt"]["mask_strategy"]
        seen = [seen] if isinstance(seen, str) else list(seen)
        return [(m if m in seen else f"{m} (adapter trained on {', '.join(seen)} only)",
                 experiment_id(ab["mask_set"] if m == default else f"{ab['mask_set']}-{m}", p))
                for m in ab["mask_strategy"]]
    if table == "panoramas":
        return [(f"{n} panoramas", experiment_id(f"{ab['set']}-n{n}", p)) for n in ab["max_panoramas"]]
    if table == "rank":
        return [(f"rank {r}", experiment_id(f"{ab['set']}-r{r}", p)) for r in ab["rank"]]
    raise PanogenError(f"table {table!r} is unknown; use one of {', '.join(TABLES)}")


def table_comparisons(cfg: dict, table: str) -> list[tuple[str, str, str]]:
    """(experiment, reference experiment, reference label) of the paired comparisons of one table:
    Table 1/2 ("r2r") compare every generated set's row (the controls' too) with DUET's (no augmentation)
    and every adapted set's row of generate.sets with every baseline set's there (adapters: false,
    i.e. PanoGen); an ablation table compares each row with its first."""
    rows = table_rows(cfg, table)
    if table != "r2r":
        (label0, exp0), *rest = rows
        return [(exp, exp0, label0) for _, exp in rest]
    sets = generated_sets(cfg)
    (duet_label, duet), *set_rows = rows
    pairs = [(exp, duet, duet_label) for _, exp in set_rows]
    # generate.sets' rows come first; the extra rows after them (the controls) have no pairs of their own
    by_set = dict(zip(cfg["generate"]["sets"], set_rows))
    for name, (_, exp) in by_set.items():
        if sets[name].adapters:
            pairs += [(exp, base_exp, base_label) for base, (base_label, base_exp) in by_set.items()
                      if not sets[base].adapters]
    return pairs


def table_controls(cfg: dict, table: str) -> tuple[str, str] | None:
    """(positive, negative) control experiments of a main table ("r2r" rows: Tables 1, 2, CVDN's,
    REVERIE's) where its rows hold one restyle and one shuffle control (experiments.extra_rows), else
    None: the table then reads each row between them (tables.control_share)."""
    if table != "r2r":
        return None
    sets = generated_sets(cfg)
    found = {setting: [n for n in cfg["experiments"]["extra_rows"] if sets[n].setting == setting]
             for setting in CONTROL_SETTINGS}
    if any(len(names) != 1 for names in found.values()):
        return None
    return tuple(set_experiment(cfg, found[setting][0]) for setting in CONTROL_SETTINGS)


def augment(cfg: dict, gen_set: str) -> dict:
    """The fine-tuning augmentation a generated set is applied with where it differs from
    agent.finetune's (experiments.augment.SET: replace_prob, replace_candidates, keep_per_episode;
    config.yaml's PanoGen set: PanoGen's own, p = 0.3)."""
    sets = configured_sets(cfg)
    for name in cfg["experiments"]["augment"]:
        if name not in sets:
            raise PanogenError(f"config: experiments.augment.{name}: no such set in generate.sets or "
                               f"generate.extra_sets ({', '.join(sets)}); name one of them or remove it")
    return cfg["experiments"]["augment"].get(gen_set, {})


def experiments(cfg: dict) -> dict[str, dict]:
    """Experiment id -> {"set": generated set or None, "replace_prob": p, "finetune": the set's
    agent.finetune overrides (experiments.augment, p aside: it is in the id)} for every table's rows,
    and for each extra set (generate.extra_sets) at its p: a target, in no table."""
    extra = [set_experiment(cfg, s) for s in cfg["generate"]["extra_sets"]]
    out = {}
    for exp in [e for table in TABLES for _, e in table_rows(cfg, table)] + extra:
        gen_set, _, p = exp.rpartition("-p")
        out[exp] = {"set": None, "replace_prob": 0.0, "finetune": {}} if exp == "none" else \
            {"set": gen_set, "replace_prob": int(p) / 100,
             "finetune": {k: v for k, v in augment(cfg, gen_set).items() if k != "replace_prob"}}
    return out
