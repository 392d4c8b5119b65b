"""Co-simulation master, scenarios, metrics, reports and the flexsat command line."""
