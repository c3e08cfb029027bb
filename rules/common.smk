# What several rule files share: where a set's views are, a local base model's weight files, the
# GPU request of a config section's device, and the log and benchmark files of a job.
import os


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
