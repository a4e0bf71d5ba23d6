"""The command-line commands (``python -m offroadlib COMMAND``), one module each, thin over the
library: ``add_arguments(parser)`` and ``run(args) -> int``; :mod:`offroadlib.cli` registers them."""
