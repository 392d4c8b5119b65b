"""Core layer: parameter set and TOML loading, port names, the Block and design-model interfaces, units, metrics.

Imports nothing else of flexsat; every other layer may import it.
"""
