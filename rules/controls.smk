# The controls (panogenpp/controls.py): generated sets of generate.extra_sets with setting restyle (the
# world renders each covered viewpoint again in another style) or shuffle (each covered viewpoint gets
# another's original views). One job per set writes every generated scan: the shuffle draws across scans.
import re


def get_controls_input(w):
    inputs = {"connectivity": [f"{DATA}/connectivity/{scan}_connectivity.json" for scan in GEN_SCANS]}
    if GEN_SETS[w.set].setting == "shuffle":
        inputs["views"] = [f"{WORK}/views/{scan}" for scan in GEN_SCANS]
    return inputs


def control_world(w):
    """The world keys a restyled house is built from (world_scan's), or None: real data."""
    world = config["world"]
    return None if world is None else pick(world, [k for k in world if k not in ("episodes", "r4r")])


def control_entries(w):
    """The plan entries of the generated scans (the Snakefile's WORLD), or None: real data."""
    return None if config["world"] is None else {scan: WORLD[scan] for scan in GEN_SCANS}


rule controls:
    input:
        unpack(get_controls_input),
    output:
        [directory(f"{WORK}/generated/{{set}}/{scan}") for scan in GEN_SCANS],
    wildcard_constraints:
        set="|".join(map(re.escape, CONTROL_SETS)),
    params:
        setting=lambda w: GEN_SETS[w.set].setting,
        scans=GEN_SCANS,
        max_per_scan=config["generate"]["max_per_scan"],  # the viewpoints the diffusion sets cover
        world=control_world,
        entries=control_entries,
        views=pick(config["views"], ["source", "width", "height", "vfov", "format"]),
        views_dir=f"{WORK}/views",
        seed=config["seed"],
    log:
        log_file("controls/{set}"),
    benchmark:
        benchmark_file("controls/{set}")
    script:
        "../workflow_scripts/controls.py"
