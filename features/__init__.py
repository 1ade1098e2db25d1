"""Identification: the recording format, output-only SSI, mode labels, modal energy, features."""
