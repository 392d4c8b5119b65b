"""Application layer: the model-fidelity validation, its report and figures, and the `flexsat` command line."""
