"""Controllers designed on the ROM: PD baseline, NMPC, NARX-NND (one interface: controllers/base.py)."""
