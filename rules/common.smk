# What several rule files share, defined here once (no rule file reads a name another rule file
# defines; tests/test_rules.py checks it): the scans, sets, experiments, seeds and tables the rules
# are wired from, where a set's views are, a local base model's weight files, the GPU request of a
# config section's device, the log and benchmark files of a job, and the config keys a step reads.
import os

from panogenpp.config import AGENT_KEYS, pick
from panogenpp.experiments import (CONTROL_SETTINGS, DIFFUSION_SETTINGS, adapter_variants, experiments,
                                   generated_sets, result_tables, set_settings, table_sets)

GEN_SETS = generated_sets(config)  # name -> GeneratedSet: the configured ones, then the ablations'
DIFFUSION_SETS = [s for s, spec in GEN_SETS.items() if spec.setting in DIFFUSION_SETTINGS]  # rule generate's
CONTROL_SETS = [s for s, spec in GEN_SETS.items() if spec.setting in CONTROL_SETTINGS]  # rule controls'
MAIN_SETS = table_sets(config)  # the main tables' rows (and Table 6's): generate.sets, experiments.extra_rows
GEN_SCANS = [s for s in SCANS if SPLIT_OF[s] in config["generate"]["splits"]]  # the scans generated sets have
CAPTION_SCANS = [s for s in SCANS if SPLIT_OF[s] in config["captions"]["splits"]]  # the captioned scans
ADAPTER_VARIANTS = adapter_variants(config)  # the adapter ablations' variants, by name
EXPERIMENTS = experiments(config)  # every fine-tuning experiment, by id
SEEDS = config["experiments"]["seeds"]  # the agents' seeds
RESULT_TABLES = result_tables()  # file name -> ResultTable(task, rows, sanity)


def views_folder(set, scan):
    """A scan's 36-view folder in a set: the original views, or a generated set's."""
    return f"{WORK}/views/{scan}" if set == "original" else f"{WORK}/generated/{set}/{scan}"


def base_weights(base):
    """A local base model's weight files (new base weights, new adapters); none for a model id."""
    parts = ["unet/diffusion_pytorch_model.safetensors", "vae/diffusion_pytorch_model.safetensors",
             "text_encoder/model.safetensors"]
    return [f"{base}/{p}" for p in parts] if os.path.isdir(base) else []


def gpus(section):
    """1 when the config section's device is a GPU (profiles/slurm turns it into --gpus=1), else 0."""
    return 1 if config[section]["device"].startswith("cuda") else 0


def log_file(job):
    """A job's log: {results}/logs/{job}.log, job a wildcard pattern such as "views/{scan}"."""
    return f"{LOGS}/{job}.log"


def benchmark_file(job):
    return f"{LOGS}/benchmarks/{job}.tsv"


def agent_settings(stage):
    """The agent keys one agent step reads (panogenpp.config.AGENT_KEYS): its rule's params, so a
    changed key reruns the steps that read it and what follows them, no other."""
    return pick(config["agent"], AGENT_KEYS[stage])


def set_generate_settings(gen_set):
    """The generate keys a set's generation reads, with the set's own overrides (set_settings)."""
    keys = ["max_per_scan", "steps", "guidance_scale", "batch_size", "group_size", "frame", "keep", "canvas",
            "loop_closure", "paste_back", "mask_strategy", "schedulers"]
    return pick(set_settings(config, GEN_SETS[gen_set])[0], keys)


def set_diffusion_settings(gen_set):
    """The diffusion keys a set's generation reads: its base models and how they run."""
    return pick(set_settings(config, GEN_SETS[gen_set])[1],
                ["text2img", "inpaint", "device", "dtype", "attention", "vae_slicing"])


def view_settings(set):
    """The views keys a reader of a set's views needs; a generated set's views are png."""
    return {**pick(config["views"], ["width", "height", "vfov"]),
            "format": config["views"]["format"] if set == "original" else "png"}
