from imitlang.cli import main

raise SystemExit(main())
