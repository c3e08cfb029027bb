"""The base diffusion models of adaptation and generation, loaded from a model id or a local folder."""
