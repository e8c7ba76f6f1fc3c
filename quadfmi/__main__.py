from quadfmi.cli import main

raise SystemExit(main())
