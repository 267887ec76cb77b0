"""NOVA simulator."""
