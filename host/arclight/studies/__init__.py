"""Simulation studies: scene generators (S1 and variants, S3), parallel runners, metrics and plots."""
