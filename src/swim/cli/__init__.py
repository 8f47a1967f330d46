"""The ``swim`` command line: one module per command group under :mod:`swim.cli.commands`."""
