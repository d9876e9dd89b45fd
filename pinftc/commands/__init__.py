"""Subcommands of the ``pinftc`` command line (see :mod:`pinftc.cli`)."""
