# PanoGen++ workflow. Targets:
#   world           the procedural Matterport3D-format world of the embedded default
#   all_views       the 36 views of every viewpoint of every scan
#   all_panoramas   stitched equirect panoramas of the original views
#   all_captions    captions of the views of the captioned splits, and captions.json
#   all_adapters    LoRA adapters of the text-to-image and inpainting models
#   all_generated   every generated environment set, stitched, and the comparison figure
# Run: snakemake --cores 2 world    (config.yaml; another config with --configfile)
from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from panogenpp.config import check_config
from panogenpp.errors import PanogenError

configfile: "config.yaml"

try:  # one clear line naming the key; then snakemake's own validation (which sets defaults)
    check_config(config, " + ".join(map(str, reversed(workflow.configfiles))) or "config")
except PanogenError as exc:
    raise WorkflowError(str(exc)) from None
validate(config, "configs/schema.yaml")

DATA = config["data_dir"]
RESULTS = config["results_dir"]
WORK = config["work_dir"]
LOGS = f"{RESULTS}/logs"

wildcard_constraints:
    scan="[A-Za-z0-9]+",

if "world" in config:  # the embedded default: scans and splits come from the world's plan
    include: "rules/world.smk"
    SPLIT_OF = {scan: e["split"] for scan, e in WORLD.items()}
else:  # real data: scans.txt and the R2R annotation files under data_dir
    from panogenpp.mp3d import split_scans
    try:
        SPLIT_OF = split_scans(DATA)
    except PanogenError as exc:
        raise WorkflowError(str(exc)) from None
SCANS = list(SPLIT_OF)

include: "rules/views.smk"
include: "rules/panoramas.smk"
include: "rules/captions.smk"
include: "rules/adapt.smk"
include: "rules/generate.smk"


rule all_views:
    input:
        expand(f"{WORK}/views/{{scan}}", scan=SCANS),


rule all_panoramas:
    input:
        expand(f"{WORK}/panoramas/original/{{scan}}", scan=SCANS),


rule all_captions:
    input:
        rules.captions_json.output,


rule all_adapters:
    input:
        expand(f"{WORK}/adapters/{{kind}}/pytorch_lora_weights.safetensors", kind=["text2img", "inpaint"]),


rule all_generated:
    input:
        expand(f"{WORK}/panoramas/{{set}}/{{scan}}", set=list(GEN_SETS), scan=GEN_SCANS),
        rules.generation_figure.output,
