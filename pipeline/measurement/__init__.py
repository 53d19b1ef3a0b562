"""From measured points to profiles the engine can use: loading, section averaging, smoothing."""

from .load import load_profile, measured_profile, sections_error, sections_error_mm

__all__ = ["load_profile", "measured_profile", "sections_error", "sections_error_mm"]
