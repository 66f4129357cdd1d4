"""uvms: the numpy reference of the UVMS control stack (Wang et al. 2023) and its tooling."""

__version__ = "0.1.0"
