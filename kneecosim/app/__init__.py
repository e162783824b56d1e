"""The app layer: the command line's commands, FMU resolution and run options, on top of
``kneecosim.orchestration`` (which never imports this package) and of ``kneecosim.fmus``."""
