"""Object recognition boosted by the place posterior and NYU Depth V2 priors."""

__version__ = '0.1.0'
