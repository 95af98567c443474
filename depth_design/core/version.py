"""The version of depth_design (stated in reports and exported code)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
