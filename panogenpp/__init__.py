"""PanoGen++: domain-adapted panoramic environment generation for Vision-and-Language Navigation."""

__version__ = "0.1.0"
