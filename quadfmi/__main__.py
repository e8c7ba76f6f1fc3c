"""``python -m quadfmi``: the command line (:func:`quadfmi.cli.console_main`)."""

try:
    from quadfmi.cli import console_main
except KeyboardInterrupt:  # Ctrl-C while the program is still being imported
    raise SystemExit(130) from None

console_main()
