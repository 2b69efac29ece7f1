from motionstereo.cli import main

raise SystemExit(main())
