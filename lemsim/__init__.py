"""lemsim: lattice element method for cemented granular solids."""

__version__ = "0.1.0"
