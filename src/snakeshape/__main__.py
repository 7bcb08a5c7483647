from snakeshape.cli import main

raise SystemExit(main())
