"""caresser-gym: the CARESSER framework (Andriella et al.) as a Gymnasium toolkit."""

__version__ = "0.1.0"
