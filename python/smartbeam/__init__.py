"""smartbeam: active vibration control of smart piezoelectric beams (Vasques & Dias Rodrigues 2006)."""

__version__ = "0.3.0"
