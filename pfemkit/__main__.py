from pfemkit.app.cli import main

raise SystemExit(main())
