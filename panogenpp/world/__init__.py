"""The procedural world: houses in Matterport3D/R2R formats for the embedded default."""

from .build import plan, scan_paths, write_annotations, write_scan

__all__ = ["plan", "scan_paths", "write_annotations", "write_scan"]
