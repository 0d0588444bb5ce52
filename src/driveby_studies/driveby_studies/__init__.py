"""Reproduction studies: simulate, sense, estimate and score the paper cases and beyond."""
