from impact_lfd.cli import main

raise SystemExit(main())
