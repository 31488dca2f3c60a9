"""mjx_walk: the descriptive walking controller of Kumar & Ruina, tuned at GPU scale in MJX."""

__version__ = "0.1.0"
