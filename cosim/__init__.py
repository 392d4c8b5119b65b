"""The co-simulation master: system files, scenarios, the FMU cache, recorder and runner."""
