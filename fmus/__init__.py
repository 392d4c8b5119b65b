"""FMI 2.0 co-simulation FMUs of the project's plants and controllers."""
