"""The version of flexcert, in one place (the facade, the packages and the build read it here)."""

__version__ = "0.2.0"
