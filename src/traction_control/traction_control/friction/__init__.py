"""Friction maps of mu against travelled distance, per side, and the preview (eq. 19-21)."""
