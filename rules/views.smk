# The 36 discretised views of every viewpoint, sliced from the skyboxes (or equirects).

def get_view_images_input(w):
    sub = "equirect_images" if config["views"]["source"] == "equirect" else "matterport_skybox_images"
    return f"{DATA}/v1/scans/{w.scan}/{sub}"


rule views:
    input:
        connectivity=f"{DATA}/connectivity/{{scan}}_connectivity.json",
        images=get_view_images_input,
    output:
        directory(f"{WORK}/views/{{scan}}"),
    params:
        views=config["views"],
    log:
        log_file("views/{scan}"),
    benchmark:
        benchmark_file("views/{scan}")
    script:
        "../workflow_scripts/views.py"
