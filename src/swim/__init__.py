"""swim: Structured World Models from Human Videos (Mendonca, Bahl, Pathak; RSS 2023) as a PyTorch library."""

__version__ = "0.1.0"
