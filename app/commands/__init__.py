"""flexsat subcommands, one module each."""
