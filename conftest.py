"""Makes the project's top-level packages importable when pytest runs from a checkout without install."""
