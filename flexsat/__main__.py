"""`python -m flexsat` is the `flexsat` command."""
from flexsat.app.cli import console

console()
