"""The procedural world: houses in Matterport3D/R2R formats for the embedded default."""

from .build import house_of, plan, scan_paths, write_annotations, write_scan

__all__ = ["house_of", "plan", "scan_paths", "write_annotations", "write_scan"]
